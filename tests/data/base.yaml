# A copy of experiments/greedy.yaml for the spec and CLI tests (no Rerun recording, to stay fast).
experiment: greedy
description: Three agents to random goals by exact greedy feedback (test copy)
seed: 1
swarm:
  n: 3
  dim: 3
  positions: {sample: normal, scale: 5}
  thrust: {sample: positive-octant}
goal:
  kind: points
  targets: {sample: normal, scale: 2}
controller:
  kind: greedy
  solver: exact
  tol: 1e-6
  max_steps: 2000
  stall_steps: 50
record:
  trajectories: true
  rerun: false
