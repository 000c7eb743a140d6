# Paper §4.2, Table 1: INFADP with MLP, SmODE, LipsNet and LTC tracking the double lane change
# under Gaussian observation noise 0, 0.05, 0.1 and 0.2, five seeds each, every run evaluated at
# its own noise level; the MPC baseline (noise-free, as in the paper) beside.
# `smode ablate --env vehicle-dlc --what nets` reads this grid (built in); every run starts from
# the vehicle-dlc scenario (scenarios/vehicle-dlc-infadp.yaml: Table 8's INFADP and network
# settings) with `net` set per variant and the values under `set` applied. LipsNet and LTC are
# not in Table 8; they keep smode's defaults, the same [64, 64] input layers as SmODE.
env: vehicle-dlc
what: nets               # this grid is for --what nets only
variants: []             # all four: mlp, smode, lipsnet, ltc
noise_kind: gaussian     # §4.2: "Gaussian noise is the noise type used"
# Standard deviations: the paper says "variance", but GOPS, which ran it, passes the level as the
# normal's std (docs/metrics.md).
levels: [0.0, 0.05, 0.1, 0.2]
seeds: 5                 # "mean ± standard deviation of five independent environmental seeds"
# Table 8 gives no budget. 200 000 environment steps (25 000 INFADP iterations of 8 steps) is
# the vehicle-dlc scenario's own: INFADP with the MLP reached its best TAR (−1.04) at about that
# point, so no network is cut short of where the baseline peaks, and every run is scored at its
# last checkpoint. Measured cost (9 000-step runs, INFADP updates included, one core each on a
# shared 2-core machine): MLP 1 500–1 700, SmODE 600–700, LipsNet 430–620, LTC 200–410 env
# steps/s, so the 80 runs are about 25 000–38 000 CPU-seconds: 3.5–5.5 h with --jobs 2.
steps: 200000
eval_episodes: 20        # per run; MPC plays the same 20 initial states of each seed
mpc_baseline: true
set: {}
