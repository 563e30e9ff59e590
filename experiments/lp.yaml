# Paper section III-D and IV, Fig. 5 and 7a: open-loop minimum-time LP (eq. 27) over N
# candidate rotations, three samplers. The plan is executed by the simulator and the
# runs table reports the solver status, N_k (segments), the plan's actuation time
# (plan_duration), its compute time (plan_seconds) and the residual, and T* (optimal_time)
# with time_ratio = plan_duration / T*; variant optimal plans T* itself.
experiment: lp
description: Open-loop LP (eq. 27) for three agents over N candidate rotations, three samplers (paper Fig. 5)
seed: 1
swarm:
  n: 3
  positions: {sample: normal, scale: 5}
  thrust: {sample: positive-octant}
goal:
  kind: points
  targets: {sample: normal, scale: 2}
controller:
  kind: lp
  sampler: euler-xyx
  rotations: 200
  order: solved
  tol: 1e-12
variants:
  euler_xyx: {}
  chain: {controller: {sampler: chain, rotations: 201}}
  haar: {controller: {sampler: haar}}
  euler_xyx_sorted: {controller: {order: sorted}}
  optimal: {controller: {kind: optimal}}         # the exact minimum time T* (docs/minimum-time.md)
