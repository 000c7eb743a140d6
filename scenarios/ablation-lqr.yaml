# Paper §4.4 / Fig. 3: SmODE's regularisers on LQR with INFADP, uniform observation noise
# 0 … 0.6, 5 seeds; every run is evaluated at its own noise level.
# `smode ablate --env lqr` reads this grid (built in); every run starts from the LQR scenario
# (scenarios/lqr-infadp.yaml) with the values under `set` applied.
noise_kind: uniform
levels: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
seeds: 5
steps: 40000
eval_episodes: 20
set: {}
