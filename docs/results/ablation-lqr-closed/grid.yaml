env: lqr
what: regularisers
variants:
- smode
- baseline
noise_kind: uniform
levels:
- 0.3
seeds: 5
steps: 40000
eval_episodes: 20
mpc_baseline: false
set: {}
