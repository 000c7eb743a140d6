env: lqr
what: smoothing
variants:
- mlp
- smode
noise_kind: uniform
levels:
- 0.4
- 0.2
seeds: 5
steps: 40000
eval_episodes: 20
mpc_baseline: false
set:
  infadp.loop_motion_penalty: 50
  infadp.loop_noise_penalty: 50
