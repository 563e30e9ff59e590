# Paper Fig. 7c (sections III-F, IV): greedy feedback for three agents with and without
# position noise (N(0, sigma^2) per coordinate, agent and control step), given the same
# initial conditions (problem_seed): Monte Carlo over the noise only. The noiseless run is
# deterministic (the exact solver draws nothing), so its repetitions coincide. tol sits
# above the noise floor; stall_steps is long so that the noise's ups and downs are not
# mistaken for a stall.
experiment: fig7c
description: Greedy feedback for three agents with and without position noise, 50 runs (paper Fig. 7c)
seed: 1
problem_seed: 1
repetitions: 50
swarm:
  n: 3
  positions: {sample: normal, scale: 5}    # reference code: randn * 5
  thrust: {sample: positive-octant}        # reference code: rand(3, n), normalized
goal:
  kind: points
  targets: {sample: normal, scale: 2}      # reference code: randn * 2
controller:
  kind: greedy
  solver: exact
  tol: 1e-3
  max_steps: 20000
  stall_steps: 2000
noise:
  position_sigma: 0.02
record:
  trajectories: false
  rerun: first
variants:
  noiseless: {noise: {position_sigma: 0.0}}
  noisy: {}
