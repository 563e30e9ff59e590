# Paper Fig. 7a (sections III-D, IV): the open-loop LP (eq. 27) over N Euler-XYX
# candidate rotations, total path length (= total actuation time: unit thrust) against N,
# with its limit T* = s1 + s2 - sign(det S) s3, the least time over all rotations
# (docs/minimum-time.md; every LP run reports it as optimal_time, and the optimal variant
# executes a T* plan). Each repetition is one problem, shared by every N (variants share
# seeds); the candidates of a smaller N are the first ones of a larger N (the sampler
# draws the angles row by row from the same stream), so the sets are nested and LP(N)
# can only decrease with N on each problem. A small N may give an infeasible LP (its
# candidates do not positively span the goal): that is data, reported as such.
experiment: fig7a
description: LP total path length against the number N of candidate rotations, with the limit T* (paper Fig. 7a)
seed: 1
repetitions: 20
swarm:
  n: 3
  positions: {sample: normal, scale: 5}    # reference code: randn * 5
  thrust: {sample: positive-octant}        # reference code: rand(3, n), normalized
goal:
  kind: points
  targets: {sample: normal, scale: 2}      # reference code: randn * 2
controller:
  kind: lp
  sampler: euler-xyx
  rotations: 200
  tol: 1e-9
record:
  trajectories: false
  rerun: none                              # plans of <= 9 segments: the tables say it all
variants:
  lp_10: {controller: {rotations: 10}}
  lp_20: {controller: {rotations: 20}}
  lp_50: {controller: {rotations: 50}}
  lp_100: {controller: {rotations: 100}}
  lp_200: {controller: {rotations: 200}}
  lp_500: {controller: {rotations: 500}}
  lp_1000: {controller: {rotations: 1000}}
  lp_2000: {controller: {rotations: 2000}}
  lp_5000: {controller: {rotations: 5000}}
  optimal: {controller: {kind: optimal}}
