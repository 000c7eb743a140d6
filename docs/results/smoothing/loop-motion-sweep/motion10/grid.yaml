env: vehicle-dlc
what: smoothing
variants:
- mlp
- smode
noise_kind: gaussian
levels:
- 0.2
seeds: 5
steps: 200000
eval_episodes: 20
mpc_baseline: false
set:
  infadp.loop_motion_penalty: 10
