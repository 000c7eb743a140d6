env: lqr
what: smoothing
variants:
- mlp
- smode
- mlp-loop1-motion1
- smode-loop1-motion1
noise_kind: uniform
levels:
- 0.4
- 0.2
seeds: 5
steps: 40000
eval_episodes: 20
mpc_baseline: true
set: {}
