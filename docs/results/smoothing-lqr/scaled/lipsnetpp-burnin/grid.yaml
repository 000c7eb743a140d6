env: lqr
what: smoothing
variants:
- lipsnet-pp
noise_kind: uniform
levels:
- 0.0
- 0.2
- 0.4
- 0.6
seeds: 5
steps: 40000
eval_episodes: 20
mpc_baseline: false
set:
  infadp.burn_in: 10
