# Paper §4.3, Table 3: MLP, SmODE, LipsNet and LTC actors trained with DSAC-T on every MuJoCo
# task that has the paper's settings (App. E, Tables 10 and 11: humanoid, pusher, hopper,
# reacher, walker2d, ant, inverted-double-pendulum), under Gaussian observation noise at each
# task's two levels, five seeds; every run evaluated at its own noise level.
# `smode ablate --what table3` reads this grid (built in); each arm (`<task>-<net>`) starts from
# its task's built-in scenario (scenarios/<task>-dsac.yaml) with `net` set. 7 tasks x 4 nets x
# 2 levels x 5 seeds = 280 runs of the paper's 1M steps: a cluster's job
# (`--launcher slurm`, docs/cluster.md); `--steps` runs a reduced version, and the summary says so.
what: table3
variants: []             # all 28 arms; e.g. [walker2d-mlp, walker2d-smode] for a subset
noise_kind: gaussian
levels: [level1, level2] # each task's own two levels (docs/envs.md; Table 7 for walker2d, ant)
seeds: 5
steps: 1000000
eval_episodes: 10
set: {}
