# Walker2d (Gymnasium Walker2d-v5; the paper used Walker2d-v3) trained with DSAC-T: the built-in
# defaults of `smode train --env walker2d` (embedded in the binary; a --scenario file or --set
# overrides them). Paper App. E: Table 10 (DSAC hyperparameters) and Table 11 (Walker2d: SmODE
# neurons [10, 6, 6], λ1 = λ2 = 1e-2). Table 10 does not say which DSAC; this is DSAC-T as GOPS
# (dsact.py) and the DSAC-T repository implement it (docs: src/algos/dsac.rs).
env: walker2d
net: smode
algo: dsac
seed: 0
# "1 million training steps" (App. E; §4.1 gives 1 million as the MuJoCo average) is read as
# 1M gradient updates (GOPS' "iterations", which its curves count; §4.1's 14 h per 1M-step MuJoCo
# run suggests it too: ~50 ms per update, against ~400 ms for 125k). Within 1M environment steps
# that means one environment step per update. Table 10's 8 interaction steps per iteration are the
# other reading: --set dsac.env_steps_per_update=8 (125k updates in 1M steps), or
# scenarios/walker2d-dsac-table10.yaml for the paper's full 8M-step protocol. docs/algorithms.md.
steps: 1000000
noise:
  kind: gaussian
  level: 0.0
dsac:
  gamma: 0.99
  tau: 0.005
  tau_b: 0.005            # GOPS: the running σ̄ rate defaults to τ
  actor_lr: 1.0e-4
  critic_lr: 1.0e-4
  alpha_lr: 3.0e-4
  initial_alpha: 0.27     # Table 10 (GOPS/DSAC-T code start at log α = 1, α = e)
  auto_alpha: true
  target_entropy: null    # −dim(A) = −6 (Table 10)
  policy_delay: 2
  critic_hidden: [256, 256, 256]
  critic_activation: gelu
  clip_sigmas: 3.0
  eps: 0.1
  target_noise_clip: 3.0
  reward_scale: 1.0       # not stated in the paper; the DSAC-T repository uses 1 (GOPS' example 0.2)
  batch_size: 256
  buffer_size: 1000000
  warmup_steps: 10000     # "buffer warm-up size", filled with the initial stochastic policy
  random_steps: 0         # "initial random interaction steps"
  env_steps_per_update: 1 # 1M updates in 1M steps (above); Table 10's ratio is 8 per update
nets:
  smode:
    input_hidden: [256, 256, 256]   # "hidden layers in input module"
    input_activation: gelu
    neurons: [10, 6, 6]             # Table 11, Walker2d
    unfolds: 6
    lambda1: 1.0e-2
    lambda2: 1.0e-2
  mlp:
    hidden: [256, 256, 256]
    activation: gelu
  lipsnet:
    hidden: [256, 256, 256]
    activation: gelu
  ltc:
    input_hidden: [256, 256, 256]
    input_activation: gelu
eval:
  interval: 10000         # 10 episodes every 10k updates: under 5% of the run's time
  episodes: 10
