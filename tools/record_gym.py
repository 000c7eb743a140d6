#!/usr/bin/env python3
"""Record Gymnasium 1.4.0 v5 MuJoCo traces for smode's parity tests (tests/mujoco_parity.rs).

Needs: pip install "gymnasium[mujoco]==1.4.0" mujoco==3.17.0 numpy  (the extra pulls imageio, packaging)
Usage: python3 tools/record_gym.py [--out tests/fixtures/gym] [task ...]

For each task the fixture holds several segments. A segment starts with a seeded
`env.reset(seed=...)` of `gym.make("<Id>-v5")` (so the TimeLimit wrapper is active) and records:
  qpos_bits / qvel_bits  the state right after reset, as IEEE-754 bit patterns (16 hex digits),
                         so that the Rust side reads it back bit for bit,
  obs0                   the reset observation,
  actions_bits           the actions passed to env.step, float64, in the task's own units,
  obs, reward, terminated, truncated  per step, as Gymnasium returns them.
A segment ends at the first terminated or truncated step or after its step budget.
Floats are written with repr (shortest round-trip form).
"""

import argparse
import json
import math
import os
import struct
import sys
import tempfile

import gymnasium as gym
import mujoco
import numpy as np

# task name -> (Gymnasium id, list of (pattern, max_steps)). Budgets keep each fixture < 300 KB.
TASKS = {
    "walker2d": ("Walker2d-v5", [("random", 150), ("constant", 300), ("sine", 150), ("bang", 300)] + [("small", 300)] * 4),
    "hopper": ("Hopper-v5", [("random", 150), ("constant", 300), ("sine", 150), ("bang", 300)] + [("small", 300)] * 4),
    "half-cheetah": ("HalfCheetah-v5", [("random", 150), ("constant", 100), ("sine", 150), ("bang", 100)]),
    "inverted-pendulum": ("InvertedPendulum-v5", [("random", 200), ("constant", 200), ("sine", 200), ("bang", 200)] + [("pd", 120)] * 3),
    "inverted-double-pendulum": (
        "InvertedDoublePendulum-v5",
        [("random", 200), ("constant", 200), ("sine", 200), ("bang", 200)] + [("small", 200)] * 8,
    ),
    "swimmer": ("Swimmer-v5", [("random", 150), ("constant", 100), ("sine", 150), ("bang", 100)]),
    "reacher": ("Reacher-v5", [("random", 60), ("constant", 60), ("sine", 60), ("bang", 60)]),
    "pusher": ("Pusher-v5", [("random", 110), ("sine", 110)]),
    "ant": ("Ant-v5", [("random", 50), ("constant", 40), ("sine", 30), ("bang", 30)]),
    "humanoid": ("Humanoid-v5", [("random", 22), ("constant", 25)]),
}


def bits(x):
    return "%016x" % struct.unpack("<Q", struct.pack("<d", float(x)))[0]


def floats(a):
    return [float(v) for v in np.asarray(a, dtype=np.float64).ravel()]


def make_action(pattern, t, low, high, rng, obs):
    mid = 0.5 * (low + high)
    half = 0.5 * (high - low)
    n = low.shape[0]
    if pattern == "random":
        # Uniform in the action space, float32 like action_space.sample(), then float64.
        return rng.uniform(low, high).astype(np.float32).astype(np.float64)
    if pattern == "small":
        # Small random actions around the middle: the walkers stay up longer before falling.
        return mid + 0.2 * half * rng.uniform(-1.0, 1.0, size=n)
    if pattern == "constant":
        # A fixed action, mixed signs, that makes the walkers fall.
        signs = np.array([1.0 if i % 2 == 0 else -0.6 for i in range(n)])
        return mid + half * signs
    if pattern == "sine":
        # Phase-shifted sinusoids, amplitude 1.2x the half range: exercises ctrl clamping.
        ph = np.arange(n) * 0.7
        return mid + 1.2 * half * np.sin(0.15 * t + ph)
    if pattern == "bang":
        # Bang-bang switching every 10 steps.
        s = 1.0 if (t // 10) % 2 == 0 else -1.0
        return mid + half * s * np.array([1.0 if i % 3 else -1.0 for i in range(n)])
    if pattern == "pd":
        # InvertedPendulum: obs = (x, theta, xdot, thetadot); a PD law on the pole angle keeps it
        # up for a while, plus a small random term so that it eventually falls.
        u = 8.0 * obs[1] + 0.8 * obs[3] + 0.05 * obs[0] + rng.uniform(-0.6, 0.6)
        return np.clip(np.array([u]), low, high)
    raise ValueError(pattern)


def record_task(task, seed0):
    env_id, patterns = TASKS[task]
    env = gym.make(env_id)
    low = env.unwrapped.action_space.low.astype(np.float64)
    high = env.unwrapped.action_space.high.astype(np.float64)
    segments = []
    for k, (pattern, max_steps) in enumerate(patterns):
        seed = seed0 + k
        obs0, _ = env.reset(seed=seed)
        data = env.unwrapped.data
        seg = {
            "seed": seed,
            "pattern": pattern,
            "qpos_bits": [bits(v) for v in data.qpos],
            "qvel_bits": [bits(v) for v in data.qvel],
            "obs0": floats(obs0),
            "actions_bits": [],
            "obs": [],
            "reward": [],
            "terminated": [],
            "truncated": [],
        }
        rng = np.random.default_rng(1000 + seed)
        obs_prev = obs0
        for t in range(max_steps):
            a = make_action(pattern, t, low, high, rng, obs_prev)
            obs, reward, terminated, truncated, _ = env.step(a)
            obs_prev = obs
            seg["actions_bits"].append([bits(v) for v in a])
            seg["obs"].append(floats(obs))
            seg["reward"].append(float(reward))
            seg["terminated"].append(bool(terminated))
            seg["truncated"].append(bool(truncated))
            if terminated or truncated:
                break
        segments.append(seg)
    env.close()
    return {
        "task": task,
        "env_id": env_id,
        "gymnasium": gym.__version__,
        "mujoco": mujoco.__version__,
        "act_low": floats(low),
        "act_high": floats(high),
        "segments": segments,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures", "gym"))
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("tasks", nargs="*")
    args = ap.parse_args()
    if gym.__version__ != "1.4.0" or mujoco.__version__ != "3.17.0":
        sys.exit(f"need gymnasium 1.4.0 and mujoco 3.17.0, found {gym.__version__} / {mujoco.__version__}")
    args.out = os.path.abspath(args.out)
    os.makedirs(args.out, exist_ok=True)
    # MuJoCo's default log handler appends warnings to MUJOCO_LOG.TXT in the working directory.
    os.chdir(tempfile.mkdtemp(prefix="record_gym_"))
    for task in args.tasks or list(TASKS):
        trace = record_task(task, args.seed)
        path = os.path.join(args.out, task + ".json")
        text = json.dumps(trace, separators=(",", ":"))
        with open(path, "w") as f:
            f.write(text)
        steps = [len(s["reward"]) for s in trace["segments"]]
        ends = ["T" if s["terminated"] and s["terminated"][-1] else ("t" if s["truncated"] and s["truncated"][-1] else "-") for s in trace["segments"]]
        print(f"{task}: {len(text) / 1024:.0f} KB, steps {steps}, ends {ends}")
        assert all(math.isfinite(r) for s in trace["segments"] for r in s["reward"])


if __name__ == "__main__":
    main()
