# Beyond the paper (its section III-G says thrust perturbations let greedy converge for
# any n > 3 agents): greedy feedback with thrust perturbations (eq. 36, sigma = 0.1) from
# the sphere of radius 5 to the origin, for n = 10 ... 100,000 agents, 20 Monte Carlo runs
# each. The tolerance is Fig. 7d's per agent (V <= 0.05 n: a mean squared distance to the
# origin of 0.1) and every run has the same budget of 2,000 control steps. `swarmctl
# reproduce scaling` draws the fraction converged, the time to converge and the wall time
# per step against n; docs/validation.md says what it shows.
experiment: scaling
description: Greedy feedback with thrust perturbations to the origin for n = 10 to 100,000 agents
seed: 7
repetitions: 20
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
  max_steps: 2000
  stall_steps: 2001
noise:
  thrust_sigma: 0.1
record:
  trajectories: false
  rerun: none
variants:
  n10: {}
  n100: {swarm: {n: 100}, controller: {tol: 5.0}}
  n1000: {swarm: {n: 1000}, controller: {tol: 50.0}}
  n10000: {swarm: {n: 10000}, controller: {tol: 500.0}}
  n100000: {swarm: {n: 100000}, controller: {tol: 5000.0}}
