# The smoothing methods (docs/algorithms.md, "Smoothing methods") on GOPS' LQR, at
# the Fig. 3 grid's uniform noise levels and budget, INFADP, beside MPC.
#   smode ablate --env lqr --what smoothing --jobs 2
env: lqr
what: smoothing
variants: []
noise_kind: uniform
levels: [0.0, 0.2, 0.4, 0.6]
seeds: 5
steps: 40000             # as scenarios/ablation-lqr.yaml
eval_episodes: 20
mpc_baseline: true
set: {}
