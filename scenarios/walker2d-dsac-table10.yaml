# Walker2d with DSAC-T under the paper's literal data ratio: Table 10's 8 interaction steps and 1
# network update per iteration, for 1M iterations (App. E's "1 million training steps" read as
# GOPS iterations), so 8M environment steps and 1M updates. Everything else is the built-in
# scenarios/walker2d-dsac.yaml (Tables 10 and 11), which keeps the 1M updates but takes one
# environment step per update to fit 1M environment steps. About 4 h of one core for the updates
# plus 7M more physics steps; outside CI.
#   smode train --scenario scenarios/walker2d-dsac-table10.yaml
env: walker2d
net: smode
algo: dsac
steps: 8000000
dsac:
  env_steps_per_update: 8 # "interaction steps per iteration" 8, "network update times per iteration" 1
eval:
  interval: 20000         # GOPS: every 2500 iterations = 20 000 env steps at 8 per iteration
  episodes: 10
