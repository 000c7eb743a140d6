env: lqr
what: smoothing
variants:
- mlp
noise_kind: uniform
levels:
- 0.2
- 0.4
- 0.6
seeds: 5
steps: 40000
eval_episodes: 20
mpc_baseline: false
set:
  infadp.loop_noise_penalty: 50
