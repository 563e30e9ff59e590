# Paper Fig. 2 (section II): the planar model. Two planar agents with different headings
# can meet at exactly one point (eq. 3, corrected in docs/errata.md), so a swarm of n
# agents has n (n - 1) / 2 potential meeting points (left panel, computed from the
# initial state in the trajectories table). Right panel: a shared rotation sequence
# (exact greedy feedback on the pair goal) brings agents 1 and 5 (0-based 0 and 4)
# together, and they meet at their eq. (3) point; the others move along.
experiment: fig2
description: Planar pairwise meeting points of five agents; greedy feedback brings agents 1 and 5 together (paper Fig. 2)
seed: 46                                 # a draw whose ten meeting points lie near the agents (readable)
swarm:
  n: 5
  dim: 2
  positions: {sample: normal, scale: 5}
  thrust: {sample: sphere}                 # unit thrust, headings uniform on the circle
goal:
  kind: pair
  agents: [0, 4]
controller:
  kind: greedy
  solver: exact
  tol: 1e-12
  max_steps: 5000
record:
  trajectories: true
  rerun: first
