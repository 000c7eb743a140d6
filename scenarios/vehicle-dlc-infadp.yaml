# Vehicle trajectory tracking, double lane change (paper §4.1–4.2, App. B.1; GOPS
# pyth_veh3dofconti) trained with INFADP: the built-in defaults of `smode train --env vehicle-dlc`
# (embedded in the binary; a --scenario file or --set overrides them). The INFADP and network
# settings are the paper's Table 8; the step budget and evaluation cadence are smode's (Table 8
# gives none; GOPS' vehicle example runs 4000 iterations of 8 env steps).
# The task's own settings (vehicle parameters, reference, reward, bounds) are the defaults of
# envs::vehicle::VehicleConfig; override any of them under env_config.vehicle, e.g.
#   --set env_config.vehicle.max_steer=0.4
env: vehicle-dlc
net: mlp
algo: infadp
seed: 0
steps: 200000
noise:
  kind: gaussian
  level: 0.0
infadp:
  gamma: 0.99
  tau: 0.2                 # Table 8 (GOPS' class default is 0.005)
  forward_step: 10         # Table 8 "prediction step"
  actor_lr: 1.0e-3
  critic_lr: 1.0e-3
  critic_hidden: [64, 64]
  critic_activation: relu
  batch_size: 64
  buffer_size: 1000000
  warmup_steps: 1000
  env_steps_per_update: 8  # Table 8 "interaction steps per iteration", one update each
  explore_std: 0.2
  # State-consistent training (docs/results/smode-readings.md): the actor's state is carried
  # through the model rollout and every predicted observation gets the run's noise. The paper's
  # zero-state reading is `preset: literal`.
  rollout_state: carry
  rollout_noise: true
  lr_schedule: constant
nets:
  lipsnet:
    # The K network's own rate at GOPS' ratio to the policy's (INFADP-LQR example: lips 1e-5 with
    # policy 3e-5), i.e. actor_lr / 3 = 1e-3 / 3; the code default 1e-5 is that example's number.
    k_lr: 3.3e-4
  mlp:
    hidden: [64, 64]
    activation: relu       # GOPS' vehicle example (Table 8 gives only the critic's)
  smode:
    input_hidden: [64, 64] # Table 8 "hidden layers in input module"
    neurons: [4, 2, 2]     # Table 8 "numbers of adaptive ODE neurons in each layer"
    lambda1: 2.0e-2
    lambda2: 2.0e-3
eval:
  interval: 4000
  episodes: 10
