env: lqr
noise_kind: uniform
levels:
- 0.0
- 0.3
- 0.6
seeds: 2
steps: 16000
eval_episodes: 20
set: {}
