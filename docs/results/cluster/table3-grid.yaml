env: lqr
what: table3
variants: []
noise_kind: gaussian
levels:
- level1
- level2
seeds: 5
steps: 20000
eval_episodes: 10
mpc_baseline: false
set: {}
