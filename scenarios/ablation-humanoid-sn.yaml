# Paper Table 4: SmODE with and without spectral normalisation of the output module on humanoid,
# DSAC-T, under Gaussian observation noise; every run evaluated at its own noise level.
# `smode ablate --env humanoid --what spectral-norm` reads this grid (built in); every run starts from
# the task's built-in scenario (scenarios/humanoid-dsac.yaml: Tables 10 and 11) with the values
# under `set` applied. Long: each run is the paper's 1M environment steps (hours per run on
# one core); it runs outside CI. Smaller budgets: --steps, --seeds, --levels.
env: humanoid
what: spectral-norm
variants: []             # both: smode (SN on), no-spectral-norm
noise_kind: gaussian
levels: [0.063, 0.13]   # humanoid's level1/level2 (docs/envs.md: walker2d's levels scaled by the observed state scale)
seeds: 5
steps: 1000000
eval_episodes: 10
set: {}
