# Every way to smooth a policy, side by side, on the double lane change. The MLP
# plain, with CAPS (two weights), with Grad-CAPS, with the action low-pass filter inside the task (two β, the
# previous filtered action in the observation), with the observation filter inside it and with
# INFADP's loop noise penalty (at the noisy levels), LipsNet, LipsNet++ and SmODE, and the MLP and SmODE with both loop charges (at the noisy levels), each trained with
# INFADP under smode's default protocol (the same for every arm), at Table 1's noise levels and
# seeds, beside MPC. The summary adds the return–smoothness Pareto front per level and
# frontier.png.
#   smode ablate --env vehicle-dlc --what smoothing --jobs 2
# Arms and their sources: docs/algorithms.md ("Smoothing methods"). The deployment-only
# filters are `smode eval --action-filter/--obs-filter` on the `mlp` runs (docs/results/
# deploy-filters.md). Measured cost as Table 1: the MLP-based arms about 2.5 CPU-minutes per
# run, SmODE about 6 (docs/results/table1-s9).
env: vehicle-dlc
what: smoothing
variants: []             # all thirteen: mlp, mlp-caps0.1, mlp-caps1, mlp-gradcaps1, mlp-afilter0.5, mlp-afilter0.8, mlp-ofilter0.5, mlp-loop1 (not at noise 0), lipsnet, lipsnet-pp, smode, mlp-loop1-motion1 and smode-loop1-motion1 (not at noise 0)
noise_kind: gaussian
levels: [0.0, 0.05, 0.1, 0.2]
seeds: 5
steps: 200000            # Table 1's budget (scenarios/table1-vehicle.yaml)
eval_episodes: 20
mpc_baseline: true
set: {}
