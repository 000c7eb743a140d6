# The smode-readings/plan20.txt pair (both INFADP loop charges, the MLP and SmODE alike) at λ_L = λ_M = 10, a decade
# from CAPS' weight 1 that the smoothing grid's loop-motion arms use; vehicle-dlc, noise 0.2.
env: vehicle-dlc
what: smoothing
variants: [mlp, smode]
noise_kind: gaussian
levels: [0.2]
seeds: 5
steps: 200000
eval_episodes: 20
mpc_baseline: false
set:
  infadp.loop_noise_penalty: 10
  infadp.loop_motion_penalty: 10
