#!/usr/bin/env python3
"""One-update parity fixtures for smode's off-policy updates, computed with PyTorch.

For each case (SAC with the MLP actor, TD3 with the MLP actor, DSAC-T with the MLP actor,
DSAC-T with the SmODE actor) this writes tests/fixtures/parity/<case>.safetensors holding

  init.<name>         the initial variables (float32), under smode's checkpoint names
  batch.<field>       one replay batch (float32): obs, act, rew, next_obs, done (+ hid, next_hid)
  noise.<k>           every standard-normal draw the three updates consume, in the order smode's
                      update draws them (float32)
  after1.<name>       every variable, Adam moment and step count, log alpha, DSAC-T's sigma-bar
  after3.<name>       (and the update counters) after 1 and after 3 updates (float64)
  metrics.<u>.<name>  the losses and statistics update u (1, 2, 3) reports (float64)

The same batch is replayed three times. The reference runs in float64 from the float32 inputs,
so a comparison measures smode's float32 error against the exact result.

Written from the papers, docs/algorithms.md and docs/networks.md, following GOPS
(Intelligent-Driving-Laboratory/GOPS at 74c3601: gops/algorithm/dsact.py, gops/algorithm/td3.py,
gops/utils/act_distribution_type.py, gops/apprfunc/mlp.py) and CleanRL (vwxyzjn/cleanrl:
cleanrl/sac_continuous_action.py, cleanrl/td3_continuous_action.py); those files were read, not
copied. Lines are cited as GOPS dsact.py:NNN, CleanRL sac:NNN and so on.

smode's documented deviations from those references, all matched here:
  * TanhGauss log-std clamped to [-20, 0.5] (GOPS' min/max_log_std, docs/networks.md), not
    CleanRL's tanh rescaling to [-5, 2] (CleanRL sac:102-103, 134-135), for SAC too.
  * The tanh log-determinant is log(1 + 1e-6 - tanh(u)^2) (GOPS act_distribution_type.py:15,48;
    CleanRL sac:148 has the same 1e-6 outside: log(1 - tanh^2 + 1e-6)).
  * SAC: the actor and alpha step on every update, after the critic step, with the updated
    critics (docs/algorithms.md, "SAC and TD3"); CleanRL steps the actor twice every second
    update (sac:275-278). alpha's loss is -log(alpha) * mean(logp + H) on the actor step's own
    sample (softlearning's log-alpha form, src/algos/temperature.rs); CleanRL uses
    -alpha * (...) on a fresh sample after the actor step (sac:289-297). alpha starts at 1
    (CleanRL's log_alpha = 0, sac:205). Critic targets are soft-updated every update
    (CleanRL target_network_frequency = 1, sac:299-304).
  * TD3: the actor steps on updates 2, 4, ... (smode counts updates from 1; CleanRL td3:255
    tests global_step the same way), with the critics just updated (CleanRL order); the actor and
    critic targets are soft-updated only on those updates (the TD3 paper and CleanRL
    td3:255-267); GOPS soft-updates every iteration (td3.py:234-251) and takes the actor
    gradient before the critic step.
  * DSAC-T: alpha starts at 0.27 (the SmODE paper's Table 10; GOPS starts log alpha at 1,
    dsact.py:63). Policy delay 2 with the iteration counted from 0 (dsact.py:335): the actor,
    alpha and all three targets step on updates 1, 3, ...; every gradient comes from the
    weights before the update (dsact.py:162-198 computes all, then __update steps).
    smode computes the actor and alpha terms only on those updates (GOPS computes and discards
    them, dsact.py:166-172), so the actor's forward, and with SmODE its spectral norm's power
    iteration, runs only then; this follows smode.
  * Twin value distribution learning picks critic 1 where Q'_1 <= Q'_2 (smode) where GOPS has
    Q'_1 < Q'_2 (dsact.py:262); a tie does not occur with these random weights.
  * sigma-bar is kept in float64 (smode's resume state); the first update sets it to the batch
    mean (dsact.py:243-251).

Choices the documents leave open, settled by reading smode's Rust (src/...):
  * The target policy's forward in DSAC-T counts as a training forward (its spectral norm does one
    power iteration, as a PyTorch module in train mode would; src/algos/dsac.rs).
  * The draws are consumed in smode's order: SAC eps_next [B, A] then eps_pi [B, A] per update;
    TD3 eps_smooth [B, A] per update; DSAC-T eps_next [B, A], eps_z [2, B] (critic 1's row, then
    critic 2's), and on policy updates eps_pi [B, A] (src/algos/{sac,td3,dsac}.rs).
  * The soft target update of DSAC-T's target policy averages the spectral norm's u and v
    buffers too (src/algos/vars.rs soft_update runs over every variable under `actor.`, and u, v
    are variables there). GOPS averages parameters only (dsact.py:353-358: `parameters()`), so
    its target's u, v move by the target's own power iterations alone. Averaging them is
    matched here (SOFT_UPDATE_SN_BUFFERS); with False, the GOPS way, the SmODE case differs
    from smode only in actor_target.out.sn_u and sn_v after the third update (by 1.6e-4
    relative), and in no weight, moment or loss.

Regenerate (from the repository root; CPU is enough):
  pip install torch safetensors numpy
  python3 tools/reference/update_parity.py
"""
import argparse
import math
import os

import torch
import torch.nn.functional as F
from safetensors.torch import save_file

torch.set_default_dtype(torch.float64)

OBS, ACT, BATCH = 4, 2, 6
HIDDEN = [8, 8]  # actor trunk (MLP) / input module (SmODE); SAC and TD3 critics
DSAC_CRITIC = [8, 8, 8]  # Table 10's three critic layers, at test size
SMODE_NEURONS = [4, 2, 2]  # [n1, act_dim, act_dim] (docs/networks.md)
UNFOLDS, ELAPSED = 6, 1.0  # Δt = 1/6 (docs/networks.md, "Δt per unfold")
LAMBDA1, LAMBDA2 = 1e-2, 1e-2  # eq. 16 weights (code defaults)
SN_EPS = 1e-12
SOFT_UPDATE_SN_BUFFERS = True  # smode's soft update covers the u, v buffers (see above)
UPDATES = 3


def f32(t):
    """The float32 value of t, carried in float64."""
    return t.to(torch.float32).to(torch.get_default_dtype())


def uniform(g, shape, lo, hi):
    return f32(torch.rand(shape, generator=g, dtype=torch.float32) * (hi - lo) + lo)


def inv_softplus(y):
    return torch.log(torch.expm1(y))


# ---------------------------------------------------------------------------------------------
# Networks (torch.nn.Linear layout [out, in]; smode's names)
# ---------------------------------------------------------------------------------------------

def linear_init(g, p, name, fan_in, fan_out):
    """torch.nn.Linear's default range U(±1/sqrt(fan_in)) for weight and bias."""
    b = 1.0 / math.sqrt(fan_in)
    p[f"{name}.weight"] = uniform(g, (fan_out, fan_in), -b, b)
    p[f"{name}.bias"] = uniform(g, (fan_out,), -b, b)


def mlp_actor_init(g, p, prefix, out_dim):
    d = OBS
    for i, h in enumerate(HIDDEN):
        linear_init(g, p, f"{prefix}trunk.{i}", d, h)
        d = h
    linear_init(g, p, f"{prefix}out", d, out_dim)


def trunk(p, prefix, x):
    """Hidden layers, each followed by the exact (erf) GELU (nets.mlp default, nn.GELU())."""
    for i in range(len(HIDDEN)):
        x = F.gelu(F.linear(x, p[f"{prefix}{i}.weight"], p[f"{prefix}{i}.bias"]))
    return x


def mlp_actor(p, prefix, obs, state=None, train=False):
    raw = F.linear(trunk(p, f"{prefix}trunk.", obs), p[f"{prefix}out.weight"], p[f"{prefix}out.bias"])
    return raw, None, torch.zeros(())


def smode_init(g, p, prefix, out_dim):
    """SmODE's variables, effective values uniform in the paper's ranges (docs/networks.md)."""
    d = OBS
    for i, h in enumerate(HIDDEN):
        linear_init(g, p, f"{prefix}input.{i}", d, h)
        d = h
    n_pre = d
    for l, n in enumerate(SMODE_NEURONS):
        q = f"{prefix}ode{l}."
        p[q + "w"] = f32(inv_softplus(uniform(g, (n_pre, n), 0.001, 1.0)))
        p[q + "gamma"] = uniform(g, (n_pre, n), 3.0, 8.0)
        p[q + "mu"] = uniform(g, (n_pre, n), 0.3, 0.8)
        p[q + "cm"] = f32(inv_softplus(uniform(g, (n,), 0.4, 0.6)))
        p[q + "vleak"] = uniform(g, (n,), -0.2, 0.2)
        linear_init(g, p, q + "h", n_pre, n)
        n_pre = n
    linear_init(g, p, f"{prefix}out", n_pre, out_dim)
    p[f"{prefix}out.bias"] = torch.zeros(out_dim)  # zero_output_bias (docs/networks.md)
    u = f32(torch.randn(out_dim, generator=g, dtype=torch.float32))
    v = f32(torch.randn(n_pre, generator=g, dtype=torch.float32))
    p[f"{prefix}out.sn_u"] = f32(u / u.norm())
    p[f"{prefix}out.sn_v"] = f32(v / v.norm())


def normalize(x):
    return x / (x.norm() + SN_EPS)


def spectral_linear(p, name, x, train):
    """torch.nn.utils.spectral_norm with one power iteration per training forward:
    v = normalize(Wᵀu), u = normalize(Wv) on the detached weight, sigma = uᵀWv, y = x(W/sigma)ᵀ + b.
    u and v are buffers: updated in place, never differentiated."""
    w = p[f"{name}.weight"]
    if train:
        with torch.no_grad():
            v = normalize(w.t() @ p[f"{name}.sn_u"])
            u = normalize(w @ v)
            p[f"{name}.sn_u"].copy_(u)
            p[f"{name}.sn_v"].copy_(v)
    u, v = p[f"{name}.sn_u"].detach(), p[f"{name}.sn_v"].detach()
    sigma = u @ (w @ v)
    return F.linear(x, w / sigma, p[f"{name}.bias"])


def smode_actor(p, prefix, obs, state, train):
    """Input MLP, three layers of smooth ODE neurons (eq. 10, 12) advanced jointly by the fused
    semi-implicit Euler step of eq. 15 (leak as printed there: conductance C_m toward v_l),
    the spectrally normalised output, and the eq. 16 penalty averaged over unfolds."""
    feat = trunk(p, f"{prefix}input.", obs)
    b = obs.shape[0]
    xs, off = [], 0
    for n in SMODE_NEURONS:
        xs.append(state[:, off:off + n] if state is not None else torch.zeros(b, n))
        off += n
    inv_dt = UNFOLDS / ELAPSED
    f_acc = torch.zeros(b)
    h2_acc = torch.zeros(b)
    for _ in range(UNFOLDS):
        new = []
        for l, x in enumerate(xs):
            q = f"{prefix}ode{l}."
            pre = feat if l == 0 else xs[l - 1]  # joint schedule: the previous unfold's states
            w = F.softplus(p[q + "w"])
            cm = F.softplus(p[q + "cm"])
            # S_i = Σ_j w_ij σ(γ_ij (x_j − μ_ij))   (eq. 12's synaptic drive, [B, n_post])
            s = (w * torch.sigmoid(p[q + "gamma"] * (pre.unsqueeze(2) - p[q + "mu"]))).sum(1)
            h = F.linear(pre, p[q + "h.weight"], p[q + "h.bias"])
            gb = torch.tanh(h)  # the bound g = tanh(h(x_pre))
            num = cm * inv_dt * x + cm * p[q + "vleak"] + s * gb
            den = cm * inv_dt + cm + s + 1e-8
            new.append(num / den)  # eq. 15
            f_acc = f_acc + (s / cm).sum(1)  # Σ_i f_i, f_i = S_i / C_m,i
            h2_acc = h2_acc + (h * h).sum(1)  # Σ_i h_i²
        xs = new
    raw = spectral_linear(p, f"{prefix}out", xs[-1], train)
    penalty = LAMBDA1 * f_acc.mean() / UNFOLDS + LAMBDA2 * h2_acc.mean() / UNFOLDS  # eq. 16
    return raw, torch.cat(xs, 1), penalty


def gauss_params(raw):
    """GOPS' StochaPolicy 'mlp_shared' head (mlp.py:206-213): mean | clamp(log_std)."""
    mean, log_std = raw.chunk(2, -1)
    return mean, log_std.clamp(-20.0, 0.5)


def tanh_gauss(mean, log_std, eps):
    """GOPS TanhGaussDistribution.rsample (act_distribution_type.py:41-51) with the draw given:
    u = mean + std·eps, a = tanh(u), log π = log N(u; mean, std) − Σ log(1 + 1e-6 − tanh² u)."""
    std = log_std.exp()
    u = mean + std * eps
    normal = torch.distributions.Independent(torch.distributions.Normal(mean, std), 1)
    logp = normal.log_prob(u) - torch.log(1 + 1e-6 - torch.tanh(u) ** 2).sum(-1)
    return torch.tanh(u), logp


def critic_init(g, p, name, hidden, out_dim):
    """Two critics, each initialised like torch.nn.Linear layers, independently."""
    for i in range(2):
        d = OBS + ACT
        for l, h in enumerate(hidden + [out_dim]):
            linear_init(g, p, f"{name}{i}.{l}", d, h)
            d = h


def critic(p, name, obs, act, act_fn, n_layers, frozen=False):
    """Both critics on (obs, act): [2, B, out]. frozen: gradients reach the action only
    (GOPS dsact.py:180-184 turns requires_grad off; detaching the weights is the same)."""
    out = []
    for i in range(2):
        x = torch.cat([obs, act], -1)
        for l in range(n_layers):
            w, b = p[f"{name}{i}.{l}.weight"], p[f"{name}{i}.{l}.bias"]
            if frozen:
                w, b = w.detach(), b.detach()
            x = F.linear(x, w, b)
            if l + 1 < n_layers:
                x = act_fn(x)
        out.append(x)
    return torch.stack(out)


def soft_update(p, src, dst, tau, names):
    """θ' ← (1 − τ)θ' + τθ over `names` (GOPS dsact.py:341-358, CleanRL sac:301-304)."""
    with torch.no_grad():
        for n in names:
            if n.startswith(src):
                t = dst + n[len(src):]
                p[t].copy_((1 - tau) * p[t] + tau * p[n])


# ---------------------------------------------------------------------------------------------
# Saving in smode's layout
# ---------------------------------------------------------------------------------------------

def stacked(p, name, n_layers):
    """smode's twin-critic layout: weight [2, in, out] (x @ W), bias [2, 1, out]."""
    out = {}
    for l in range(n_layers):
        out[f"{name}.{l}.weight"] = torch.stack([p[f"{name}{i}.{l}.weight"].t() for i in range(2)])
        out[f"{name}.{l}.bias"] = torch.stack([p[f"{name}{i}.{l}.bias"] for i in range(2)]).unsqueeze(1)
    return out


def variables(p, critics, n_layers):
    """Every variable under smode's names: actors and log α as they are, critics stacked."""
    out = {k: v.detach().clone() for k, v in p.items() if not k.startswith(tuple(c for c in critics))}
    for c in critics:
        out.update(stacked(p, c, n_layers))
    return out


def adam_state(opt, names, params, prefix, critics, n_layers):
    """Adam moments as smode saves them: <prefix><param>.adam_m|v and <prefix>step."""
    out = {}
    step = 0
    m = {n: opt.state[params[n]]["exp_avg"] if params[n] in opt.state else torch.zeros_like(params[n]) for n in names}
    v = {n: opt.state[params[n]]["exp_avg_sq"] if params[n] in opt.state else torch.zeros_like(params[n]) for n in names}
    for n in names:
        if params[n] in opt.state:
            step = int(opt.state[params[n]]["step"])
    for moments, suffix in ((m, "adam_m"), (v, "adam_v")):
        plain = {n: t for n, t in moments.items() if not n.startswith(tuple(critics))}
        for n, t in plain.items():
            out[f"{prefix}{n}.{suffix}"] = t.detach().clone()
        for c in critics:
            st = stacked(moments, c, n_layers)
            for n, t in st.items():
                out[f"{prefix}{n}.{suffix}"] = t.detach().clone()
    out[f"{prefix}step"] = torch.tensor([float(step)])
    return out


def make_batch(g, state_dim):
    """One replay batch; the third sample is terminal. A stored recurrent state (SmODE) inside
    (−0.5, 0.5), where a trained network's states lie."""
    b = {
        "obs": f32(torch.randn(BATCH, OBS, generator=g, dtype=torch.float32)),
        "act": uniform(g, (BATCH, ACT), -0.95, 0.95),
        "rew": f32(torch.randn(BATCH, generator=g, dtype=torch.float32)),
        "next_obs": f32(torch.randn(BATCH, OBS, generator=g, dtype=torch.float32)),
        "done": torch.tensor([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
    }
    if state_dim:
        b["hid"] = uniform(g, (BATCH, state_dim), -0.5, 0.5)
        b["next_hid"] = uniform(g, (BATCH, state_dim), -0.5, 0.5)
    return b


class Noise:
    """The standard-normal draws, recorded in the order the update consumes them."""

    def __init__(self, g):
        self.g = g
        self.drawn = []

    def normal(self, *shape, force=None):
        x = f32(torch.randn(shape, generator=self.g, dtype=torch.float32))
        if force is not None:  # (index, value): put one draw where a clip acts
            x[force[0]] = force[1]
        self.drawn.append(x)
        return x


def scalar(x):
    return torch.tensor([float(x)])


# ---------------------------------------------------------------------------------------------
# SAC (CleanRL sac_continuous_action.py; docs/algorithms.md "SAC and TD3")
# ---------------------------------------------------------------------------------------------

def sac(seed=1):
    g = torch.Generator().manual_seed(seed)
    gamma, tau, lr, h_bar = 0.99, 0.005, 3e-4, -float(ACT)
    p = {}
    mlp_actor_init(g, p, "actor.", 2 * ACT)
    critic_init(g, p, "critic", HIDDEN, 1)
    for k in [k for k in p if k.startswith("critic")]:
        p[k.replace("critic", "critic_target", 1)] = p[k].clone()
    p["log_alpha"] = torch.tensor([math.log(1.0)])  # CleanRL sac:205
    init = variables(p, ("critic_target", "critic"), 3)
    for t in p.values():
        t.requires_grad_(True)
    batch = make_batch(g, 0)
    noise = Noise(g)
    names = sorted(p)
    actor_names = [n for n in names if n.startswith("actor.")]
    critic_names = [n for n in names if n.startswith("critic") and not n.startswith("critic_target")]
    q_opt = torch.optim.Adam([p[n] for n in critic_names], lr=lr)
    pi_opt = torch.optim.Adam([p[n] for n in actor_names], lr=lr)
    a_opt = torch.optim.Adam([p["log_alpha"]], lr=lr)
    relu = F.relu  # CleanRL sac:96-97
    obs, act, rew, obs2, done = (batch[k] for k in ("obs", "act", "rew", "next_obs", "done"))
    out, metrics = {}, {}
    for u in range(1, UPDATES + 1):
        alpha = p["log_alpha"].exp().item()
        # Soft TD target from the current policy at s' (CleanRL sac:257-262).
        with torch.no_grad():
            mean2, log_std2 = gauss_params(mlp_actor(p, "actor.", obs2)[0])
            a2, logp2 = tanh_gauss(mean2, log_std2, noise.normal(BATCH, ACT))
            q_next = critic(p, "critic_target", obs2, a2, relu, 3).squeeze(-1).min(0).values
            y = rew + (1 - done) * gamma * (q_next - alpha * logp2)
        q = critic(p, "critic", obs, act, relu, 3).squeeze(-1)
        loss_q = F.mse_loss(q[0], y) + F.mse_loss(q[1], y)  # CleanRL sac:264-268
        q_opt.zero_grad()
        loss_q.backward()
        q_opt.step()
        # Actor with the updated critics (CleanRL sac:279-287), α from the same sample.
        mean, log_std = gauss_params(mlp_actor(p, "actor.", obs)[0])
        a_new, logp = tanh_gauss(mean, log_std, noise.normal(BATCH, ACT))
        q_pi = critic(p, "critic", obs, a_new, relu, 3, frozen=True).squeeze(-1).min(0).values
        objective = (alpha * logp - q_pi).mean()
        loss_alpha = -(p["log_alpha"] * (logp.detach() + h_bar).mean()).sum()
        pi_opt.zero_grad()
        a_opt.zero_grad()
        (objective + loss_alpha).backward()
        pi_opt.step()
        a_opt.step()
        soft_update(p, "critic", "critic_target", tau, critic_names)  # every update (sac:299-304)
        metrics[u] = {
            "critic_loss": loss_q.item(),
            "q_mean": q[0].mean().item(),
            "actor_loss": objective.item(),
            "alpha": alpha,
            "entropy": -logp.mean().item(),
            "penalty": 0.0,
        }
        if u in (1, UPDATES):
            s = variables(p, ("critic_target", "critic"), 3)
            s.update(adam_state(pi_opt, actor_names, p, "opt.actor.", (), 0))
            s.update(adam_state(q_opt, critic_names, p, "opt.critic.", ("critic",), 3))
            s.update(adam_state(a_opt, ["log_alpha"], p, "opt.alpha.", (), 0))
            out[u] = s
    return init, batch, noise.drawn, out, metrics


# ---------------------------------------------------------------------------------------------
# TD3 (CleanRL td3_continuous_action.py; the TD3 paper's target schedule)
# ---------------------------------------------------------------------------------------------

def td3(seed=2):
    g = torch.Generator().manual_seed(seed)
    gamma, tau, lr = 0.99, 0.005, 3e-4
    policy_noise, noise_clip, delay = 0.2, 0.5, 2
    p = {}
    mlp_actor_init(g, p, "actor.", ACT)
    critic_init(g, p, "critic", HIDDEN, 1)
    for k in [k for k in p if k.startswith("actor.")]:
        p["actor_target." + k[len("actor."):]] = p[k].clone()
    for k in [k for k in p if k.startswith("critic")]:
        p[k.replace("critic", "critic_target", 1)] = p[k].clone()
    init = variables(p, ("critic_target", "critic"), 3)
    for t in p.values():
        t.requires_grad_(True)
    batch = make_batch(g, 0)
    noise = Noise(g)
    names = sorted(p)
    actor_names = [n for n in names if n.startswith("actor.")]
    critic_names = [n for n in names if n.startswith("critic") and not n.startswith("critic_target")]
    q_opt = torch.optim.Adam([p[n] for n in critic_names], lr=lr)
    pi_opt = torch.optim.Adam([p[n] for n in actor_names], lr=lr)
    relu = F.relu
    obs, act, rew, obs2, done = (batch[k] for k in ("obs", "act", "rew", "next_obs", "done"))
    out, metrics = {}, {}
    for u in range(1, UPDATES + 1):
        with torch.no_grad():
            # Target policy smoothing (CleanRL td3:232-238; GOPS td3.py:168-177). One draw of the
            # first update is put beyond 2.5 so the noise clip at 0.5 acts.
            eps = noise.normal(BATCH, ACT, force=((1, 0), 2.8) if u == 1 else None)
            a2 = torch.tanh(mlp_actor(p, "actor_target.", obs2)[0])
            a2 = (a2 + (policy_noise * eps).clamp(-noise_clip, noise_clip)).clamp(-1.0, 1.0)
            q_next = critic(p, "critic_target", obs2, a2, relu, 3).squeeze(-1).min(0).values
            y = rew + (1 - done) * gamma * q_next  # CleanRL td3:241-242
        q = critic(p, "critic", obs, act, relu, 3).squeeze(-1)
        loss_q = F.mse_loss(q[0], y) + F.mse_loss(q[1], y)  # CleanRL td3:246-247
        q_opt.zero_grad()
        loss_q.backward()
        q_opt.step()
        m = {"critic_loss": loss_q.item(), "q_mean": q[0].mean().item()}
        if u % delay == 0:  # CleanRL td3:255
            a_pi = torch.tanh(mlp_actor(p, "actor.", obs)[0])
            objective = -critic(p, "critic", obs, a_pi, relu, 3, frozen=True)[0].squeeze(-1).mean()
            pi_opt.zero_grad()
            objective.backward()
            pi_opt.step()
            soft_update(p, "critic", "critic_target", tau, critic_names)  # td3:262-267
            soft_update(p, "actor.", "actor_target.", tau, actor_names)
            m.update({"actor_loss": objective.item(), "penalty": 0.0})
        metrics[u] = m
        if u in (1, UPDATES):
            s = variables(p, ("critic_target", "critic"), 3)
            s.update(adam_state(pi_opt, actor_names, p, "opt.actor.", (), 0))
            s.update(adam_state(q_opt, critic_names, p, "opt.critic.", ("critic",), 3))
            s["td3.iteration"] = scalar(u)
            out[u] = s
    return init, batch, noise.drawn, out, metrics


# ---------------------------------------------------------------------------------------------
# DSAC-T (GOPS dsact.py; docs/algorithms.md "DSAC-T")
# ---------------------------------------------------------------------------------------------

def dsac(net, seed):
    g = torch.Generator().manual_seed(seed)
    gamma, tau, tau_b = 0.99, 0.005, 0.005
    actor_lr, critic_lr, alpha_lr = 1e-4, 1e-4, 3e-4
    h_bar, delay, bias, xi = -float(ACT), 2, 0.1, 3.0  # dsact.py:96, 286, 310
    layers = len(DSAC_CRITIC) + 1
    p = {}
    if net == "mlp":
        mlp_actor_init(g, p, "actor.", 2 * ACT)
        actor, state_dim = mlp_actor, 0
    else:
        smode_init(g, p, "actor.", 2 * ACT)
        actor, state_dim = smode_actor, sum(SMODE_NEURONS)
    critic_init(g, p, "critic", DSAC_CRITIC, 2)
    for k in [k for k in p if k.startswith("actor.")]:
        p["actor_target." + k[len("actor."):]] = p[k].clone()
    for k in [k for k in p if k.startswith("critic")]:
        p[k.replace("critic", "critic_target", 1)] = p[k].clone()
    p["log_alpha"] = torch.tensor([math.log(0.27)])  # Table 10 (GOPS: 1, dsact.py:63)
    init = variables(p, ("critic_target", "critic"), layers)
    buffers = {n for n in p if n.endswith((".sn_u", ".sn_v"))}
    for n, t in p.items():
        if n not in buffers:
            t.requires_grad_(True)
    batch = make_batch(g, state_dim)
    noise = Noise(g)
    names = sorted(p)
    actor_names = [n for n in names if n.startswith("actor.") and n not in buffers]
    critic_names = [n for n in names if n.startswith("critic") and not n.startswith("critic_target")]
    q_opt = torch.optim.Adam([p[n] for n in critic_names], lr=critic_lr)  # one per critic in
    pi_opt = torch.optim.Adam([p[n] for n in actor_names], lr=actor_lr)  # GOPS: the same, Adam
    a_opt = torch.optim.Adam([p["log_alpha"]], lr=alpha_lr)  # being element-wise
    gelu = F.gelu
    obs, act, rew, obs2, done = (batch[k] for k in ("obs", "act", "rew", "next_obs", "done"))
    hid, hid2 = batch.get("hid"), batch.get("next_hid")
    sigma_bar = None
    out, metrics = {}, {}
    for it in range(UPDATES):
        u = it + 1
        policy_step = it % delay == 0  # dsact.py:335
        alpha = p["log_alpha"].exp().item()
        # Targets from the target policy and target critics (dsact.py:237-239, 254-262).
        with torch.no_grad():
            raw2, _, _ = actor(p, "actor_target.", obs2, hid2, True)
            a2, logp2 = tanh_gauss(*gauss_params(raw2), noise.normal(BATCH, ACT))
            zt = critic(p, "critic_target", obs2, a2, gelu, layers)
            q_next, s_next = zt[..., 0], F.softplus(zt[..., 1])  # mlp.py:291-296
            # z = Q' + clamp(ε, −3, 3)·σ' (dsact.py:220-227); one draw forced past the clip.
            eps_z = noise.normal(2, BATCH, force=((0, 1), -3.6) if u == 1 else None)
            z_next = q_next + eps_z.clamp(-3.0, 3.0) * s_next
            first = q_next[0] <= q_next[1]
            q_min = torch.where(first, q_next[0], q_next[1])  # dsact.py:261
            z_min = torch.where(first, z_next[0], z_next[1])  # dsact.py:262
            y_q = rew + (1 - done) * gamma * (q_min - alpha * logp2)  # dsact.py:304-306
            y_z = rew + (1 - done) * gamma * (z_min - alpha * logp2)  # dsact.py:307-309
        zc = critic(p, "critic", obs, act, gelu, layers)
        q, sig = zc[..., 0], F.softplus(zc[..., 1])
        batch_mean = sig.detach().mean(1)
        if sigma_bar is None:  # dsact.py:243-251
            sigma_bar = batch_mean.clone()
        else:
            sigma_bar = (1 - tau_b) * sigma_bar + tau_b * batch_mean
        loss_q = torch.zeros(())
        for i in range(2):
            qd, sd = q[i].detach(), sig[i].clamp(min=0.0).detach()  # dsact.py:284-285
            y_b = qd + (y_z - qd).clamp(-xi * sigma_bar[i], xi * sigma_bar[i])  # dsact.py:310-312
            loss_q = loss_q + (sigma_bar[i] ** 2 + bias) * torch.mean(  # dsact.py:288-298
                -(y_q - qd) / (sd ** 2 + bias) * q[i]
                - ((qd - y_b) ** 2 - sd ** 2) / (sd ** 3 + bias) * sig[i]
            )
        m = {
            "critic_loss": loss_q.item(),
            "q_mean": q[0].mean().item(),
            "sigma_mean": sig[0].mean().item(),
            "sigma_bar1": sigma_bar[0].item(),
            "sigma_bar2": sigma_bar[1].item(),
            "alpha": alpha,
        }
        total = loss_q
        if policy_step:
            raw, _, penalty = actor(p, "actor.", obs, hid, True)
            a_new, logp = tanh_gauss(*gauss_params(raw), noise.normal(BATCH, ACT))
            q_new = critic(p, "critic", obs, a_new, gelu, layers, frozen=True)[..., 0]
            objective = (alpha * logp - q_new.min(0).values).mean()  # dsact.py:315-321
            loss_alpha = -(p["log_alpha"] * (logp.detach() + h_bar).mean()).sum()  # :323-329
            total = total + objective + penalty + loss_alpha
            m.update({
                "actor_loss": objective.item(),
                "entropy": -logp.mean().item(),
                "penalty": penalty.item(),
            })
        q_opt.zero_grad()
        pi_opt.zero_grad()
        a_opt.zero_grad()
        total.backward()
        q_opt.step()  # dsact.py:332-333
        if policy_step:  # dsact.py:335-358
            pi_opt.step()
            a_opt.step()
            soft_update(p, "critic", "critic_target", tau, critic_names)
            targets = [n for n in names if n.startswith("actor.")]
            if not SOFT_UPDATE_SN_BUFFERS:
                targets = actor_names
            soft_update(p, "actor.", "actor_target.", tau, targets)
        metrics[u] = m
        if u in (1, UPDATES):
            s = variables(p, ("critic_target", "critic"), layers)
            s.update(adam_state(pi_opt, actor_names, p, "opt.actor.", (), 0))
            s.update(adam_state(q_opt, critic_names, p, "opt.critic.", ("critic",), layers))
            s.update(adam_state(a_opt, ["log_alpha"], p, "opt.alpha.", (), 0))
            s["dsac.sigma_bar"] = sigma_bar.clone()
            s["dsac.iteration"] = scalar(u)
            out[u] = s
    return init, batch, noise.drawn, out, metrics


CASES = {
    "sac_mlp": lambda: sac(),
    "td3_mlp": lambda: td3(),
    "dsac_mlp": lambda: dsac("mlp", 3),
    "dsac_smode": lambda: dsac("smode", 4),
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="tests/fixtures/parity")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    for name, run in CASES.items():
        init, batch, drawn, after, metrics = run()
        t = {}
        t.update({f"init.{k}": v.to(torch.float32).contiguous() for k, v in init.items()})
        t.update({f"batch.{k}": v.to(torch.float32).contiguous() for k, v in batch.items()})
        t.update({f"noise.{k}": v.to(torch.float32).contiguous() for k, v in enumerate(drawn)})
        for u, s in after.items():
            t.update({f"after{u}.{k}": v.detach().to(torch.float64).contiguous() for k, v in s.items()})
        for u, m in metrics.items():
            t.update({f"metrics.{u}.{k}": scalar(v) for k, v in m.items()})
        # One metadata entry: safetensors writes several in no fixed order, and the files
        # should come out byte for byte the same on every regeneration.
        meta = {"source": f"tools/reference/update_parity.py, case {name}, torch {torch.__version__}"}
        path = os.path.join(args.out, f"{name}.safetensors")
        save_file(t, path, metadata=meta)
        print(f"{path}: {len(t)} tensors, {len(drawn)} draws")


if __name__ == "__main__":
    main()
