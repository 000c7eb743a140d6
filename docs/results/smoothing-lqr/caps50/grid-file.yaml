# CAPS on LQR at a weight scaled to its return: λ_T = λ_S = 50, the factor by which LQR's actor
# loss exceeds vehicle-dlc's (the loop charges' scaled weight, docs/results/smoothing.md "Both loop
# charges on LQR"); at λ = 1 CAPS' terms are 0.01–0.3% of LQR's actor loss. The plain `mlp` arm
# with both CAPS weights through `set:`, every level of the smoothing grid.
env: lqr
what: smoothing
variants: [mlp]
noise_kind: uniform
levels: [0.0, 0.2, 0.4, 0.6]
seeds: 5
steps: 40000
eval_episodes: 20
mpc_baseline: false
set:
  caps.lambda_t: 50
  caps.lambda_s: 50
