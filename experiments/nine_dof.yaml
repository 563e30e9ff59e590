# Reference code NineDoF.m: nine agents, three each steered to the planes x = 0, y = 0, z = 0.
experiment: nine_dof
description: Nine agents, three each to x = 0, y = 0 and z = 0 (reference NineDoF.m)
seed: 1
swarm:
  n: 9
  positions: {sample: normal, scale: 5}
  thrust: {sample: sphere}
goal:
  kind: coordinates
  targets:
    - {agent: 0, axis: x}
    - {agent: 1, axis: x}
    - {agent: 2, axis: x}
    - {agent: 3, axis: y}
    - {agent: 4, axis: y}
    - {agent: 5, axis: y}
    - {agent: 6, axis: z}
    - {agent: 7, axis: z}
    - {agent: 8, axis: z}
controller:
  kind: greedy
  tol: 1e-8
  max_steps: 20000
