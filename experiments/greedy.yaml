# Paper Fig. 6a: three agents steered to random goals by closed-loop greedy control.
experiment: greedy
description: Three agents to random goals by exact greedy feedback (paper Fig. 6a-b)
seed: 1
swarm:
  n: 3
  dim: 3
  positions: {sample: normal, scale: 5}   # reference code: randn * 5
  thrust: {sample: positive-octant}       # reference code: rand(3, n), normalized
goal:
  kind: points
  targets: {sample: normal, scale: 2}     # reference code: randn * 2
controller:
  kind: greedy
  solver: exact
  tol: 1e-6
  max_steps: 10000
  stall_steps: 50
record:
  trajectories: true
  rerun: true
