# Paper App. D, Table 7: MLP, SmODE, LipsNet and LTC actors trained with TD3 on Walker2d and Ant
# under Gaussian observation noise 0.05 and 0.1 (the two tasks' level1 and level2), five seeds.
# `smode ablate --what td3` reads this grid (built in); each arm (`<task>-<net>`) starts from its
# task's built-in scenario with `algo: td3` and `net` set (TD3's own settings: src/algos/td3.rs,
# docs/algorithms.md). 2 tasks x 4 nets x 2 levels x 5 seeds = 80 runs of 1M steps.
what: td3
variants: []
noise_kind: gaussian
levels: [0.05, 0.1]
seeds: 5
steps: 1000000
eval_episodes: 10
set: {}
