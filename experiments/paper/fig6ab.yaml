# Paper Fig. 6a-b (section III-F): three agents steered to random goals by greedy
# feedback, eq. (33) with eq. (31)'s step; the objective decreases monotonically.
# Beyond the paper: the exact rotation (Wahba's problem, one SVD) against the reference
# code's Nelder-Mead search over XYX angles, on the same problems (variants share seeds).
# The check: from every state on Nelder-Mead's path, the exact rotation's step lowers V at
# least as much as Nelder-Mead's. Nelder-Mead costs about 10 ms a step (the exact rotation
# 0.05 ms), so its runs are capped at 50 time units.
# The step budget follows a rule, not a guess (docs/greedy.md#how-fast): exact greedy falls
# by a fixed factor per step set by how nearly coplanar the three thrusts are, which predicts
# each problem's steps from its start; max_steps is at least twice the largest prediction
# over these ten problems (28,590, repetition 2; in a 500-problem pilot no run needed more
# than 1.9 times its prediction).
experiment: fig6ab
description: Greedy feedback, three agents to goals, exact vs Nelder-Mead (paper Fig. 6a-b)
seed: 3
repetitions: 10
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
  tol: 1e-6
  max_steps: 60000
  stall_steps: 50
record:
  trajectories: true
  rerun: first
variants:
  exact: {}
  nelder_mead: {controller: {solver: nelder-mead, mode: 3, max_time: 50}}
