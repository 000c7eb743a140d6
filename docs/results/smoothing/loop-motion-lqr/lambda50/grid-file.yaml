# The loop charges on LQR at a weight scaled to its return: λ_L = λ_M = 50, the factor by which
# LQR's actor loss exceeds vehicle-dlc's at the end of training (46× SmODE, 58× MLP; at λ = 1 the
# charges are 0.1–0.2% of LQR's actor loss against 10–20% on vehicle-dlc).
env: lqr
what: smoothing
variants: [mlp, smode]
noise_kind: uniform
levels: [0.4, 0.2]
seeds: 5
steps: 40000
eval_episodes: 20
mpc_baseline: false
set:
  infadp.loop_noise_penalty: 50
  infadp.loop_motion_penalty: 50
