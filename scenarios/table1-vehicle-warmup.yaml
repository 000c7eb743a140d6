# Beyond the paper: the SmODE row of Table 1 (scenarios/table1-vehicle.yaml) again, with the
# actor's penalty ramped in linearly over the first quarter of each run
# (`infadp.penalty_warmup: 0.25`) instead of at full weight from the first update.
# Why: at Table 8's λ1 = 2e-2 one seed in five (seed 3) closed every synapse of SmODE's second
# ODE layer within its first 500 updates and held a constant action for the rest of the run, at
# every noise level (docs/results/table1.md). Everything else is the Table 1 grid's.
# Measured: no seed collapses, but SmODE ends rougher than the MLP (+62% fluctuation at 0.2).
# smode --out runs/t1w ablate --config scenarios/table1-vehicle-warmup.yaml
env: vehicle-dlc
what: nets
variants: [smode]
noise_kind: gaussian
levels: [0.0, 0.05, 0.1, 0.2]
seeds: 5
steps: 200000
eval_episodes: 20
mpc_baseline: false      # the Table 1 grid has it; the MLP row it is compared with is there too
set:
  infadp.penalty_warmup: 0.25
