# Paper Fig. 7d (red line): ten agents from the sphere of radius 5 to the origin, no
# perturbations. More than three agents with arbitrary goals exceed the nine
# controllable DOF, so greedy stalls at a local minimum and says so.
experiment: ten_to_origin
description: Ten agents from radius 5 to the origin without perturbations; greedy stalls (paper Fig. 7d)
seed: 1
swarm:
  n: 10
  positions: {sample: sphere, radius: 5}
  thrust: {sample: positive-octant}
goal:
  kind: origin
controller:
  kind: greedy
  tol: 1.0
  max_steps: 20000
  stall_steps: 100
