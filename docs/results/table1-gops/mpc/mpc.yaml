horizon: 20
iterations: 3
first_iterations: 20
gamma: 1.0
fd_step: 0.0001
margin: 0.001
damping:
- 0.0001
- 0.01
- 0.1
- 1.0
- 10.0
tol: 1e-9
mask_done: false
