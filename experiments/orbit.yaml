# Paper section III-B, Fig. 3 and 4: station keeping of seven agents by revolutions.
# Revolving about one local axis drifts every agent by [2 pi v_x / w, 0, 0] per cycle
# (a helix); the eight half-revolutions of eq. (7) close in both composition frames.
# The eq7 variants at w = 1, 2, 4 have the same max_deviation_x_rate: the deviation
# scales as 1/w.
experiment: orbit
description: Station keeping of seven agents, single-axis helix vs the closed eq. (7) orbit (paper Fig. 3-4)
seed: 1
swarm:
  n: 7
  positions: {sample: normal, scale: 5}
  thrust: {sample: sphere}
goal:
  kind: start
controller:
  kind: orbit
  sequence: eq7
  rate: 1.0
  cycles: 2
  frame: body
  substeps: 16
  tol: 1e-12
variants:
  single_axis: {controller: {sequence: single-axis, axis: x, cycles: 4}}
  eq7_body: {}
  eq7_world: {controller: {frame: world}}
  eq7_w2: {controller: {rate: 2.0}}
  eq7_w4: {controller: {rate: 4.0}}
