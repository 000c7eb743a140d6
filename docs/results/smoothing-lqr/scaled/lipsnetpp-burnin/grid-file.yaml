# LipsNet++ on LQR with INFADP's burn-in of 10 observations, its window (on vehicle-dlc the
# grid's LipsNet++ without burn-in fails and with it tracks; docs/results/smoothing.md).
env: lqr
what: smoothing
variants: [lipsnet-pp]
noise_kind: uniform
levels: [0.0, 0.2, 0.4, 0.6]
seeds: 5
steps: 40000
eval_episodes: 20
mpc_baseline: false
set:
  infadp.burn_in: 10
