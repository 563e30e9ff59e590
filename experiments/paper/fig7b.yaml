# Paper Fig. 7b (sections III-E, IV): feedback with eq. (31)'s step and three ways to
# choose the held rotation: (i) random (Haar), (ii) the LP-selected rotations (reference
# ClosedloopLP: the open-loop LP over 201 chain rotations first, then a fresh chain of 51
# whenever the best step falls below 0.02), (iii) greedy (exact). Variants share seeds, so the three methods meet the same problems.
# Thrust directions are uniform on the sphere: the reference code's positive-octant
# thrusts are nearly parallel, and on most such problems random rotations do not
# converge within max_steps, which leaves too few problems to compare on.
experiment: fig7b
description: Feedback with random, LP-selected and greedy rotations, three agents (paper Fig. 7b)
seed: 1
repetitions: 30
swarm:
  n: 3
  positions: {sample: normal, scale: 5}    # reference code: randn * 5
  thrust: {sample: sphere}
goal:
  kind: points
  targets: {sample: normal, scale: 2}      # reference code: randn * 2
controller:
  kind: greedy
  solver: exact
  tol: 1e-4
  max_steps: 5000
  stall_steps: 200
record:
  trajectories: false
  rerun: first
variants:
  random: {controller: {kind: random, sampler: haar}}     # tol, max_steps, stall_steps as above
  lp_select: {controller: {kind: lp_select, sampler: chain, first_candidates: 201, candidates: 51, min_step: 0.02}}
  greedy: {}
