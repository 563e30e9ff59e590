# Paper section III-E and IV, Fig. 7b: closed loop with eq. (31)'s step and three ways
# to choose the rotation: random, LP-selected (reference ClosedloopLP) and greedy.
# All variants start from the same problem (same seed).
experiment: feedback
description: Feedback with random, LP-selected and greedy rotations for three agents (paper Fig. 7b)
seed: 3
swarm:
  n: 3
  positions: {sample: normal, scale: 5}
  thrust: {sample: positive-octant}
goal:
  kind: points
  targets: {sample: normal, scale: 2}
controller:
  kind: greedy
  tol: 1e-4
  max_steps: 20000
  stall_steps: 200
variants:
  random: {controller: {kind: random, sampler: haar}}     # tol, max_steps, stall_steps as above
  lp_select: {controller: {kind: lp_select, sampler: chain, first_candidates: 201, candidates: 51, min_step: 0.02}}
  greedy: {}
