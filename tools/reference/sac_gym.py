#!/usr/bin/env python3
"""Reference SAC (Haarnoja et al. 2018, automatic alpha) in PyTorch on Gymnasium, written for
smode's docs/results/mujoco.md: the learning curve that "what users run today" gives on this
machine, beside smode's. It is a diagnostic, not part of smode.

Settings: the SAC paper's and common defaults (CleanRL, SB3): twin Q [256, 256] ReLU, actor
[256, 256] ReLU with a tanh-Gaussian head (log std in [-5, 2]), Adam 3e-4 for actor, critics
and alpha, batch 256, gamma 0.99, tau 0.005, 1 update per environment step, target entropy
-dim(A), 5,000 uniform-random steps before learning. Every --eval-every steps, --eval-episodes
deterministic episodes (tanh of the mean) on a separate env; prints `step,tar` lines.

With --checkpoint FILE, every evaluation also saves the whole run (networks, optimisers,
replay buffer, random generators, the simulator's mjData and the time limit's counter) to
FILE, and a run started with an existing FILE continues from it exactly, printing only the
rows after it (append them: `>>`). A run stopped between evaluations loses only the steps
since the last one.

  pip install torch gymnasium==1.4.0 mujoco==3.17.0 imageio packaging
  python3 tools/reference/sac_gym.py --env Hopper-v5 --steps 100000 --seed 0 > sac.csv
  python3 tools/reference/sac_gym.py --env Hopper-v5 --steps 200000 --seed 1 \
      --checkpoint ref-s1.pt >> ref-s1.csv     # the same line again continues it
"""
import argparse
import os
import pickle
import time

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

p = argparse.ArgumentParser()
p.add_argument("--env", default="Hopper-v5")
p.add_argument("--steps", type=int, default=100_000)
p.add_argument("--seed", type=int, default=0)
p.add_argument("--start", type=int, default=5_000)
p.add_argument("--eval-every", type=int, default=5_000)
p.add_argument("--eval-episodes", type=int, default=10)
p.add_argument("--threads", type=int, default=1)
p.add_argument("--checkpoint", default=None, help="save at every evaluation; resume from it")
args = p.parse_args()
torch.set_num_threads(args.threads)
torch.manual_seed(args.seed)
rng = np.random.default_rng(args.seed)

env = gym.make(args.env)
eval_env = gym.make(args.env)
obs_dim = env.observation_space.shape[0]
act_dim = env.action_space.shape[0]
act_scale = float(env.action_space.high[0])
GAMMA, TAU, LR, BATCH, H = 0.99, 0.005, 3e-4, 256, 256


def mlp(i, o):
    return nn.Sequential(nn.Linear(i, H), nn.ReLU(), nn.Linear(H, H), nn.ReLU(), nn.Linear(H, o))


class Actor(nn.Module):
    def __init__(self):
        super().__init__()
        self.net = mlp(obs_dim, 2 * act_dim)

    def forward(self, o):
        mu, log_std = self.net(o).chunk(2, -1)
        return mu, log_std.clamp(-5, 2)

    def sample(self, o):
        mu, log_std = self(o)
        std = log_std.exp()
        u = mu + std * torch.randn_like(mu)
        a = torch.tanh(u)
        logp = (-0.5 * ((u - mu) / std) ** 2 - log_std - 0.5 * np.log(2 * np.pi)).sum(-1)
        logp = logp - (2 * (np.log(2) - u - F.softplus(-2 * u))).sum(-1)
        return a, logp


actor = Actor()
q1, q2 = mlp(obs_dim + act_dim, 1), mlp(obs_dim + act_dim, 1)
q1_t, q2_t = mlp(obs_dim + act_dim, 1), mlp(obs_dim + act_dim, 1)
q1_t.load_state_dict(q1.state_dict())
q2_t.load_state_dict(q2.state_dict())
log_alpha = torch.zeros(1, requires_grad=True)
opt_pi = torch.optim.Adam(actor.parameters(), lr=LR)
opt_q = torch.optim.Adam(list(q1.parameters()) + list(q2.parameters()), lr=LR)
opt_a = torch.optim.Adam([log_alpha], lr=LR)
target_entropy = -act_dim

cap = args.steps
B_o = np.zeros((cap, obs_dim), np.float32)
B_a = np.zeros((cap, act_dim), np.float32)
B_r = np.zeros(cap, np.float32)
B_o2 = np.zeros((cap, obs_dim), np.float32)
B_d = np.zeros(cap, np.float32)


def evaluate():
    total = []
    for k in range(args.eval_episodes):
        o, _ = eval_env.reset(seed=10_000 + k)
        ret, done = 0.0, False
        while not done:
            with torch.no_grad():
                mu, _ = actor(torch.as_tensor(o, dtype=torch.float32))
            o, r, term, trunc, _ = eval_env.step(act_scale * torch.tanh(mu).numpy())
            ret += r
            done = term or trunc
        total.append(ret)
    return float(np.mean(total))


import mujoco  # noqa: E402  (after gymnasium, which loads it)


def save(path, t, o, wall):
    w = env
    while not hasattr(w, "_elapsed_steps"):
        w = w.env
    state = {
        "t": t, "o": o, "wall": wall,
        "nets": [m.state_dict() for m in (actor, q1, q2, q1_t, q2_t)],
        "opts": [x.state_dict() for x in (opt_pi, opt_q, opt_a)],
        "log_alpha": log_alpha.detach().clone(),
        "buffer": [x[:t].copy() for x in (B_o, B_a, B_r, B_o2, B_d)],
        "rng": pickle.dumps(rng), "torch_rng": torch.get_rng_state(),
        "env_data": pickle.dumps(env.unwrapped.data), "elapsed": w._elapsed_steps,
        "env_rng": pickle.dumps(env.unwrapped.np_random),
    }
    torch.save(state, path + ".tmp")
    os.replace(path + ".tmp", path)


def load(path):
    global rng
    s = torch.load(path, weights_only=False)
    for m, sd in zip((actor, q1, q2, q1_t, q2_t), s["nets"]):
        m.load_state_dict(sd)
    for x, sd in zip((opt_pi, opt_q, opt_a), s["opts"]):
        x.load_state_dict(sd)
    with torch.no_grad():
        log_alpha.copy_(s["log_alpha"])
    for dst, src in zip((B_o, B_a, B_r, B_o2, B_d), s["buffer"]):
        dst[: len(src)] = src
    rng = pickle.loads(s["rng"])
    torch.set_rng_state(s["torch_rng"])
    env.reset(seed=args.seed)  # builds the wrappers' state; everything below overwrites it
    mujoco.mj_copyData(env.unwrapped.data, env.unwrapped.model, pickle.loads(s["env_data"]))
    w = env
    while not hasattr(w, "_elapsed_steps"):
        w = w.env
    w._elapsed_steps = s["elapsed"]
    env.unwrapped._np_random = pickle.loads(s["env_rng"])
    return s["t"], s["o"], s["wall"]


if args.checkpoint and os.path.exists(args.checkpoint):
    start_t, o, wall0 = load(args.checkpoint)
else:
    start_t, wall0 = 0, 0.0
    o, _ = env.reset(seed=args.seed)
    print("step,tar,wall_s", flush=True)
t0 = time.time() - wall0
for t in range(start_t + 1, args.steps + 1):
    if t <= args.start:
        a = rng.uniform(-1, 1, act_dim).astype(np.float32)
    else:
        with torch.no_grad():
            a, _ = actor.sample(torch.as_tensor(o, dtype=torch.float32))
        a = a.numpy()
    o2, r, term, trunc, _ = env.step(act_scale * a)
    i = t - 1
    B_o[i], B_a[i], B_r[i], B_o2[i], B_d[i] = o, a, r, o2, float(term)
    o = o2
    if term or trunc:
        o, _ = env.reset()
    if t > args.start:
        idx = rng.integers(0, t, BATCH)
        bo, ba, br, bo2, bd = (torch.as_tensor(x[idx]) for x in (B_o, B_a, B_r, B_o2, B_d))
        alpha = log_alpha.exp().detach()
        with torch.no_grad():
            a2, logp2 = actor.sample(bo2)
            x2 = torch.cat([bo2, a2], -1)
            qt = torch.min(q1_t(x2), q2_t(x2)).squeeze(-1) - alpha * logp2
            y = br + GAMMA * (1 - bd) * qt
        x = torch.cat([bo, ba], -1)
        loss_q = F.mse_loss(q1(x).squeeze(-1), y) + F.mse_loss(q2(x).squeeze(-1), y)
        opt_q.zero_grad()
        loss_q.backward()
        opt_q.step()
        an, logp = actor.sample(bo)
        xn = torch.cat([bo, an], -1)
        loss_pi = (alpha * logp - torch.min(q1(xn), q2(xn)).squeeze(-1)).mean()
        opt_pi.zero_grad()
        loss_pi.backward()
        opt_pi.step()
        loss_a = -(log_alpha * (logp.detach() + target_entropy)).mean()
        opt_a.zero_grad()
        loss_a.backward()
        opt_a.step()
        with torch.no_grad():
            for net, tgt in ((q1, q1_t), (q2, q2_t)):
                for pp, pt in zip(net.parameters(), tgt.parameters()):
                    pt.mul_(1 - TAU).add_(TAU * pp)
    if t % args.eval_every == 0:
        print(f"{t},{evaluate():.1f},{time.time() - t0:.1f}", flush=True)
        if args.checkpoint:
            save(args.checkpoint, t, o, time.time() - t0)
