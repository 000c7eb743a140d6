# Paper §4.2, Table 1 under the other noise protocol: observation noise only on the replayed
# observation o_0 of INFADP's model rollout (GOPS), not on the predicted ones. Everything else is
# the built-in Table 1 grid (scenarios/table1-vehicle.yaml) under smode's defaults, so the two
# tables differ only in `infadp.rollout_noise`, applied to every net alike.
#   smode ablate --env vehicle-dlc --what nets --config scenarios/table1-vehicle-gops-noise.yaml
env: vehicle-dlc
what: nets
variants: []
noise_kind: gaussian
levels: [0.0, 0.05, 0.1, 0.2]
seeds: 5
steps: 200000
eval_episodes: 20
mpc_baseline: true
set:
  infadp.rollout_noise: false
