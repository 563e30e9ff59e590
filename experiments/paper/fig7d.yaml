# Paper Fig. 7d (sections III-G, IV): ten agents from the sphere of radius 5 to the
# origin by greedy feedback, given the same initial conditions (problem_seed). Ten
# agents are more than the nine controllable DOF: without perturbations greedy stalls
# at a local minimum; with thrust-vector perturbations (eq. 36, sigma = 0.1 after each
# translation) every run converges (sum of squared errors <= 1, i.e. V <= 0.5).
# Monte Carlo over the perturbations only.
experiment: fig7d
description: Ten agents to the origin with and without thrust perturbations, 50 runs (paper Fig. 7d)
seed: 1
problem_seed: 1
repetitions: 50
swarm:
  n: 10
  positions: {sample: sphere, radius: 5}
  thrust: {sample: positive-octant}
goal:
  kind: origin
controller:
  kind: greedy
  solver: exact
  tol: 0.5
  max_steps: 20000
  stall_steps: 200
noise:
  thrust_sigma: 0.1
record:
  trajectories: false
  rerun: first
variants:
  unperturbed: {noise: {thrust_sigma: 0.0}}
  perturbed: {}
