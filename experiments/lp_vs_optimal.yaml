# The paper's Fig. 7a with its limit drawn in: the LP (eq. 27) over N Euler-XYX candidate
# rotations against the exact minimum time T* = s1 + s2 - sign(det S) s3 of the same
# three-agent problem (docs/minimum-time.md). Every LP run reports optimal_time and
# time_ratio = LP(N) / T* (>= 1, approaching 1 as N grows); the optimal variant gives 1.
# Five problems (repetitions), the same five for every variant; a small N may give an
# infeasible LP (its candidates do not positively span the goal), reported as such.
experiment: lp_vs_optimal
description: LP(N) total time over the minimum time T* for N = 20 ... 5000 (paper Fig. 7a and its limit)
seed: 1
repetitions: 5
swarm:
  n: 3
  positions: {sample: normal, scale: 5}   # reference code: randn * 5
  thrust: {sample: positive-octant}       # reference code: rand(3, n), normalized
goal:
  kind: points
  targets: {sample: normal, scale: 2}     # reference code: randn * 2
controller:
  kind: lp
  sampler: euler-xyx
  rotations: 200
  tol: 1e-12
record:
  rerun: none                             # plans of <= 9 segments: the tables say it all
variants:
  lp_20: {controller: {rotations: 20}}
  lp_50: {controller: {rotations: 50}}
  lp_100: {controller: {rotations: 100}}
  lp_200: {controller: {rotations: 200}}
  lp_500: {controller: {rotations: 500}}
  lp_1000: {controller: {rotations: 1000}}
  lp_5000: {controller: {rotations: 5000}}
  optimal: {controller: {kind: optimal}}
