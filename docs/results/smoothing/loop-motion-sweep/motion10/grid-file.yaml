# The motion charge alone at λ_M = 10 (λ_L = 0), the MLP and SmODE alike, vehicle-dlc, noise 0.2:
# which of the two charges does the work of the pair at λ = 10 (λ_L = 10 alone is plan18.txt;
# λ_M = 1 alone is plan21.txt).
env: vehicle-dlc
what: smoothing
variants: [mlp, smode]
noise_kind: gaussian
levels: [0.2]
seeds: 5
steps: 200000
eval_episodes: 20
mpc_baseline: false
set:
  infadp.loop_motion_penalty: 10
