# Paper Fig. 4 (section III-B, eq. 7): the eight half-revolutions
# Rx(pi) Ry(-pi) Rx(-pi) Ry(pi) Rx(-pi) Ry(pi) Rx(pi) Ry(-pi) = I about the current local
# axes return all seven agents of Fig. 3 to their starts; the largest excursion scales
# as 1 / w (variants at w = 1, 2, 4, 8), and the orbit closes about the world axes too.
experiment: fig4
description: Closed orbits of seven agents under eq. (7), at several revolution rates (paper Fig. 4)
seed: 1
swarm:
  n: 7
  positions: {sample: normal, scale: 6}
  thrust: {sample: sphere}
goal:
  kind: start
controller:
  kind: orbit
  sequence: eq7
  rate: 1.0
  cycles: 1
  frame: body
  substeps: 32
  tol: 1e-12
variants:
  w1: {}
  w2: {controller: {rate: 2.0}}
  w4: {controller: {rate: 4.0}}
  w8: {controller: {rate: 8.0}}
  w1_world: {controller: {frame: world}}
