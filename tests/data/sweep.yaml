# A small, fast sweep for the sweep tests: ten agents to the origin with thrust
# perturbations (paper Fig. 7d), capped at a few hundred steps.
experiment: sweep
description: test sweep
seed: 7
swarm:
  n: 10
  positions: {sample: sphere, radius: 5}
  thrust: {sample: positive-octant}
goal:
  kind: origin
controller:
  kind: greedy
  tol: 0.5
  max_steps: 300
  stall_steps: 100
noise:
  thrust_sigma: 0.1
record:
  trajectories: true
  rerun: none
