# Three agents chase the fourth, which moves too (paper section III-C: four agents
# have one meeting point; `swarmctl analyze` computes it from eq. 26).
experiment: chase
description: Three agents chase the fourth by exact greedy feedback
seed: 2
swarm:
  n: 4
  positions: {sample: normal, scale: 5}
  thrust: {sample: sphere}
goal:
  kind: agent
  agent: 3
controller:
  kind: greedy
  tol: 1e-8
  max_steps: 50000
