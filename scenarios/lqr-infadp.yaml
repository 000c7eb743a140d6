# LQR (paper App. B.2; GOPS pyth_lq s2a1) trained with INFADP.
# Paper Table 8 gives INFADP's settings for the vehicle task; the LQR table (Table 9) was lost in
# extraction, so values not in Table 8 are GOPS' LQ example or chosen here (see docs/results/lqr.md).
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
  gamma: 0.995          # 0.99 in GOPS; its stationary optimum is 0.6% off the 200-step optimum
  tau: 0.2              # paper Table 8, GOPS LQ example
  forward_step: 10      # the paper's prediction step
  actor_lr: 1.0e-3
  critic_lr: 1.0e-3
  critic_hidden: [64, 64]
  critic_activation: gelu
  batch_size: 64
  buffer_size: 100000
  warmup_steps: 1000
  env_steps_per_update: 8
  explore_std: 0.0      # GOPS LQ example; the model rollout explores the state space itself
nets:
  mlp:
    hidden: [64, 64]
    activation: gelu
eval:
  interval: 8000
  episodes: 10
