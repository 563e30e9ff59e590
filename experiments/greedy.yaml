# Paper Fig. 6a-b: three agents steered to random goals by closed-loop greedy control,
# once with the exact rotation (Wahba's problem) and once with the reference code's
# Nelder-Mead search over XYX angles. Both variants start from the same seed.
experiment: greedy
description: Three agents to random goals by greedy feedback, exact vs Nelder-Mead (paper Fig. 6a-b)
seed: 3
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
  rerun: first
variants:
  exact: {}
  nelder_mead: {controller: {solver: nelder-mead, mode: 3}}
