# Paper section III-G, Fig. 7d: ten agents from the sphere of radius 5 to the origin by
# greedy feedback. More agents than the nine controllable DOF: without perturbations
# greedy stalls at a local minimum (and says at which objective); with thrust-vector
# perturbations (eq. 36) after each translation it converges (sum of squared errors
# <= 1, i.e. V <= 0.5). Noise comes from its own seeded stream.
experiment: perturbation
description: Ten agents to the origin, with and without thrust perturbations (paper Fig. 7d)
seed: 1
swarm:
  n: 10
  positions: {sample: sphere, radius: 5}
  thrust: {sample: positive-octant}
goal:
  kind: origin
controller:
  kind: greedy
  tol: 0.5
  max_steps: 20000
  stall_steps: 200
noise:
  thrust_sigma: 0.1
  position_sigma: 0.0
variants:
  unperturbed: {noise: {thrust_sigma: 0.0}}
  perturbed: {}
