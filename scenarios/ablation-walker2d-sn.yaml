# Paper Table 4: SmODE with and without spectral normalisation of the output module on walker2d,
# DSAC-T, under Gaussian observation noise; every run evaluated at its own noise level.
# `smode ablate --env walker2d --what spectral-norm` reads this grid (built in); every run starts from
# the task's built-in scenario (scenarios/walker2d-dsac.yaml: Tables 10 and 11) with the values
# under `set` applied. Long: each run is the paper's 1M environment steps (hours per run on
# one core); it runs outside CI. Smaller budgets: --steps, --seeds, --levels.
env: walker2d
what: spectral-norm
variants: []             # both: smode (SN on), no-spectral-norm
noise_kind: gaussian
levels: [0.05, 0.1]   # walker2d's two levels (paper Table 7: 0.05 and 0.1)
seeds: 5
steps: 1000000
eval_episodes: 10
set: {}
