# INFADP's loop noise penalty alone on LQR at a weight scaled to its return: λ_L = 50 (the factor
# by which LQR's actor loss exceeds vehicle-dlc's; docs/results/smoothing.md "Both loop charges on
# LQR"). The plain `mlp` arm through `set:`; λ_L needs noise, so only the noisy levels.
env: lqr
what: smoothing
variants: [mlp]
noise_kind: uniform
levels: [0.2, 0.4, 0.6]
seeds: 5
steps: 40000
eval_episodes: 20
mpc_baseline: false
set:
  infadp.loop_noise_penalty: 50
