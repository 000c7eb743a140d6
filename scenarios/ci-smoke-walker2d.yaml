# A tiny Walker2d run for CI: a few hundred steps with small networks, to check that training,
# evaluation, progress.csv and checkpoints work end to end (not that anything is learnt).
# Works with every --net and --algo dsac | sac | td3.
env: walker2d
net: smode
algo: dsac
seed: 0
steps: 400
dsac:
  critic_hidden: [32, 32]
  batch_size: 32
  buffer_size: 1000
  warmup_steps: 100
  env_steps_per_update: 2
sac:
  critic_hidden: [32, 32]
  batch_size: 32
  buffer_size: 1000
  warmup_steps: 100
  random_steps: 50
td3:
  critic_hidden: [32, 32]
  batch_size: 32
  buffer_size: 1000
  warmup_steps: 100
  random_steps: 50
nets:
  smode:
    input_hidden: [16]
    neurons: [8, 6, 6]
  mlp:
    hidden: [16, 16]
  lipsnet:
    hidden: [16, 16]
    k_hidden: [8]
  ltc:
    input_hidden: [16]
    units: 8
eval:
  interval: 200
  episodes: 1
