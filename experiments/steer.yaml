# Paper section III-A, eq. (4)-(6): one agent, one rotation, one translation.
experiment: steer
description: Steer one agent to a goal with one rotation and one translation (eq. 4-6)
seed: 1
swarm:
  n: 1
  positions: {sample: normal, scale: 5}
  thrust: {sample: sphere}
goal:
  kind: points
  targets: {sample: normal, scale: 2}
controller:
  kind: steer
  tol: 1e-12
