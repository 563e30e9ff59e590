# Paper Fig. 6c-d (sections III-C, III-F): four agents move towards their running mean
# until they meet, by exact greedy feedback. Four agents can meet at one point only,
# eq. (26) (the 9x9 system of eq. 24 computed from the initial positions and thrusts);
# the greedy run ends there. Repetitions: other problems, for the same claims.
experiment: fig6cd
description: Four agents meet at their running mean, at eq. (26)'s point (paper Fig. 6c-d)
seed: 2
repetitions: 10
swarm:
  n: 4
  positions: {sample: normal, scale: 5}
  thrust: {sample: sphere}
goal:
  kind: mean
controller:
  kind: greedy
  solver: exact
  tol: 1e-10
  max_steps: 20000
record:
  trajectories: true
  rerun: first
