# LQR (paper App. B.2; GOPS pyth_lq s2a1) trained with INFADP: the built-in defaults of
# `smode train --env lqr` (embedded in the binary; a --scenario file or --set overrides them).
# Paper Table 8 gives INFADP's settings for the vehicle task; the LQR table (Table 9) was lost in
# extraction, so the rest is GOPS' LQ example (infadp_mlp_lqs2a1_offserial.py) or measured here
# (docs/results/lqr.md).
env: lqr
net: mlp
algo: infadp
seed: 0
steps: 160000
noise:
  kind: gaussian
  level: 0.0
env_config:
  init_low: [-1.0, -1.0]
  init_high: [1.0, 1.0]
infadp:
  gamma: 0.99
  tau: 0.2              # paper Table 8, GOPS LQ example
  forward_step: 10      # the paper's prediction step
  actor_lr: 3.0e-4      # GOPS LQ example
  critic_lr: 8.0e-4     # GOPS LQ example
  critic_hidden: [64, 64]
  critic_activation: gelu
  batch_size: 256       # 64 in Table 8; 256 halves the run-to-run spread on LQR (docs/results/lqr.md)
  # 20k, not GOPS' 100k: early policies of LipsNet, LTC and SmODE leave the box and reach the
  # ±20 state bound; with 100k those transitions stay in the buffer for most of the run, the critic
  # fits targets of order 1e3 (loss ~1e6) and the actors drift (docs/results/lqr.md).
  buffer_size: 20000
  warmup_steps: 1000
  env_steps_per_update: 8
  explore_std: 0.0      # GOPS LQ example; the model rollout explores the state space itself
  # State-consistent training (docs/results/smode-readings.md): the actor's state is carried
  # through the model rollout and every predicted observation gets the run's noise. The paper's
  # zero-state reading is `preset: literal`.
  rollout_state: carry
  rollout_noise: true
  # Linear decay to 0 and clipping at norm 1 (GOPS: constant, no clipping): without them the
  # recurrent and Lipschitz-normalised actors oscillate around the optimum late in the run.
  lr_schedule: linear
  max_grad_norm: 1.0
nets:
  lipsnet:
    # The K network's own rate at GOPS' ratio to the policy's (INFADP-LQR example: lips 1e-5 with
    # policy 3e-5), i.e. actor_lr / 3 = 3e-4 / 3; the code default 1e-5 is that example's number.
    k_lr: 1.0e-4
  mlp:
    hidden: [64, 64]
    activation: gelu
  smode:
    input_hidden: [64, 64]
    neurons: [4, 1, 1]     # [n1, act_dim, act_dim]; the LQR row of the paper's tables was lost
    lambda1: 1.0e-3        # assumed (Table 9 lost); 1e-2 pulls the policy off the optimum
    lambda2: 1.0e-3
    leak: eq15
    zero_output_bias: true
eval:
  interval: 8000
  episodes: 10
