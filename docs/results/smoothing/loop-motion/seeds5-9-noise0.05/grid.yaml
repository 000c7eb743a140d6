env: vehicle-dlc
what: smoothing
variants:
- mlp-loop1-motion1
- smode-loop1-motion1
noise_kind: gaussian
levels:
- 0.05
seeds: 10
steps: 200000
eval_episodes: 20
mpc_baseline: true
set: {}
