# Paper Fig. 6a-b (section III-F): three agents steered to random goals by greedy
# feedback, eq. (33) with eq. (31)'s step; the objective decreases monotonically.
# Beyond the paper: the exact rotation (Wahba's problem, one SVD) against the reference
# code's Nelder-Mead search over XYX angles, on the same problems (variants share seeds).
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
  max_steps: 10000
  stall_steps: 50
record:
  trajectories: true
  rerun: first
variants:
  exact: {}
  nelder_mead: {controller: {solver: nelder-mead, mode: 3}}
