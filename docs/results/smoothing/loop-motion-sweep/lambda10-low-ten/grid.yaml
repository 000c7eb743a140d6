env: vehicle-dlc
what: smoothing
variants:
- mlp
- smode
noise_kind: gaussian
levels:
- 0.05
- 0.1
seeds: 10
steps: 200000
eval_episodes: 20
mpc_baseline: false
set:
  infadp.loop_motion_penalty: 10
  infadp.loop_noise_penalty: 10
