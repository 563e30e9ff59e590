# Paper Fig. 6c-d: four agents move towards their running mean until they meet.
experiment: meet_mean
description: Four agents meet at their running mean by exact greedy feedback (paper Fig. 6c-d)
seed: 1
swarm:
  n: 4
  positions: {sample: normal, scale: 5}
  thrust: {sample: sphere}
goal:
  kind: mean
controller:
  kind: greedy
  tol: 1e-8
  max_steps: 20000
