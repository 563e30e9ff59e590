# Paper Fig. 5 (sections III-D, IV): open-loop minimum-time LP (eq. 27) over N = 200
# Euler-XYX candidate rotations, for two agents (left) and three agents (right), unit
# thrust. All agents translate together, so they travel the same distance and, since the
# plan realizes the goal exactly only when it is complete, reach their goals at the same
# time: at the end of the plan.
experiment: fig5
description: Open-loop LP for two and three agents; all reach their goals at the end of the plan (paper Fig. 5)
seed: 2
swarm:
  n: 3
  positions: {sample: normal, scale: 5}    # reference code: randn * 5
  thrust: {sample: sphere}
goal:
  kind: points
  targets: {sample: normal, scale: 2}      # reference code: randn * 2
controller:
  kind: lp
  sampler: euler-xyx
  rotations: 200
  order: solved
  tol: 1e-10
variants:
  two: {swarm: {n: 2}}
  three: {}
