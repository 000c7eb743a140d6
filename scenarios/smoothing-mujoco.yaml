# The smoothing methods (docs/algorithms.md, "Smoothing methods") on a MuJoCo task,
# DSAC-T with the task's paper settings, at the task's two noise levels (docs/envs.md). It takes
# --env: `smode ablate --env walker2d --what smoothing --launcher slurm` (1M steps per run,
# 100 runs: a cluster's job, docs/cluster.md).
what: smoothing
variants: []
noise_kind: gaussian
levels: [level1, level2]
seeds: 5
steps: 1000000
eval_episodes: 10
set: {}
