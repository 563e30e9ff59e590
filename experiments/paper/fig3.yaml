# Paper Fig. 3 (section III-B): revolving at a constant rate w about one local axis.
# In the plane (top) every agent circles with radius |v| / w and returns after each
# revolution; in space (bottom) the seven agents follow helices: each revolution about
# local x displaces agent i by [2 pi v_x / w, 0, 0] (w = 1 here, four revolutions).
# The same seven agents (seed, sampler) as Fig. 4.
experiment: fig3
description: Single-axis revolutions, planar circles and 3D helices of seven agents (paper Fig. 3)
seed: 1
swarm:
  n: 7
  positions: {sample: normal, scale: 6}
  thrust: {sample: sphere}
goal:
  kind: start
controller:
  kind: orbit
  sequence: single-axis
  axis: x
  rate: 1.0
  cycles: 4
  frame: body
  substeps: 64                             # recorded points per revolution (each integrated exactly)
  tol: 1e-12
variants:
  helix: {}
  planar: {swarm: {dim: 2}, controller: {axis: z, cycles: 1}}
