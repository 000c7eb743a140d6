env: walker2d
net: smode
algo: dsac
seed: 2
steps: 300000
num_envs: 1
noise:
  kind: gaussian
  level: 0.0
env_config:
  init_low:
  - -1.0
  - -1.0
  init_high:
  - 1.0
  - 1.0
nets:
  mlp:
    hidden:
    - 256
    - 256
    - 256
    activation: gelu
  smode:
    input_hidden:
    - 256
    - 256
    - 256
    input_activation: gelu
    neurons:
    - 10
    - 6
    - 6
    unfolds: 6
    elapsed_time: 1.0
    lambda1: 0.001
    lambda2: 0.001
    leak: eq15
    schedule: joint
    penalty_at: mean_over_unfolds
    spectral_norm: true
    zero_output_bias: true
    reset_state_every_step: false
  lipsnet:
    hidden:
    - 256
    - 256
    - 256
    activation: gelu
    local_lips: true
    k_hidden:
    - 32
    k_init: 1.0
    lambda: 0.001
    eps: 0.0001
    k_lr: 0.00001
  ltc:
    input_hidden:
    - 256
    - 256
    - 256
    input_activation: gelu
    input_last_linear: true
    units: 0
    unfolds: 6
    elapsed_time: 1.0
    implicit_param_constraints: true
    reset_state_every_step: false
infadp:
  gamma: 0.99
  tau: 0.2
  forward_step: 10
  actor_lr: 0.001
  critic_lr: 0.001
  critic_hidden:
  - 64
  - 64
  critic_activation: gelu
  batch_size: 64
  buffer_size: 100000
  warmup_steps: 1000
  env_steps_per_update: 8
  explore_std: 0.2
  rollout_state: carry
  rollout_noise: true
  burn_in: 0
  value_input: obs
  max_grad_norm: null
  lr_schedule: constant
  penalty_warmup: 0.0
dsac:
  gamma: 0.99
  tau: 0.005
  tau_b: 0.005
  actor_lr: 0.0001
  critic_lr: 0.0001
  alpha_lr: 0.0003
  initial_alpha: 0.27
  auto_alpha: true
  target_entropy: null
  policy_delay: 2
  critic_hidden:
  - 256
  - 256
  - 256
  critic_activation: gelu
  clip_sigmas: 3.0
  eps: 0.1
  target_noise_clip: 3.0
  reward_scale: 1.0
  batch_size: 256
  buffer_size: 1000000
  warmup_steps: 10000
  random_steps: 0
  env_steps_per_update: 1
  actor_state: stored
  burn_in: 0
sac:
  gamma: 0.99
  tau: 0.005
  actor_lr: 0.0003
  critic_lr: 0.0003
  alpha_lr: 0.0003
  initial_alpha: 1.0
  auto_alpha: true
  target_entropy: null
  critic_hidden:
  - 256
  - 256
  critic_activation: relu
  reward_scale: 1.0
  batch_size: 256
  buffer_size: 1000000
  warmup_steps: 10000
  random_steps: 10000
  env_steps_per_update: 1
  actor_state: stored
  burn_in: 0
td3:
  gamma: 0.99
  tau: 0.005
  actor_lr: 0.0003
  critic_lr: 0.0003
  critic_hidden:
  - 256
  - 256
  critic_activation: relu
  policy_noise: 0.2
  noise_clip: 0.5
  policy_delay: 2
  explore_std: 0.1
  reward_scale: 1.0
  batch_size: 256
  buffer_size: 1000000
  warmup_steps: 10000
  random_steps: 10000
  env_steps_per_update: 1
  actor_state: stored
  burn_in: 0
eval:
  interval: 10000
  episodes: 10
  stateless: true
preset: default
