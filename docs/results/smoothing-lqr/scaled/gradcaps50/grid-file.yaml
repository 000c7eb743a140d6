# Grad-CAPS on LQR at a weight scaled to its return: λ_T = 50 (CAPS' and the loop charges' scaled
# weight, docs/results/smoothing-lqr.md "CAPS at a weight scaled to LQR's loss"); Grad-CAPS has no
# spatial term (the ASAP authors' baseline, src/algos/caps.rs). The plain `mlp` arm through `set:`.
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
  caps.temporal: grad_caps
