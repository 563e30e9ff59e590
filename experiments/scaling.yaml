# Beyond the paper (its section III-G says thrust perturbations let greedy converge for any
# n > 3 agents): how fast. Greedy feedback (exact rotation) with thrust perturbations (eq. 36)
# brings n agents from the sphere of radius 5 to the origin, with Fig. 7d's tolerance per
# agent (V <= 0.05 n: tol = 0.05 n in every variant), 10 runs per point. Each variant is one
# point (n, sigma); its name's first word is its role (swarmctl/paper/scaling_law.py):
#   fit-     the grid the law is fitted on: n = 10 to 1,000, sigma = 0.02 to 0.2;
#   flat-    sigma = 0.5 to 10, where the law flattens (thrust directions redrawn every step);
#   heldout- three points off the grid whose steps and times were predicted from the fit and
#            committed before they ran;
#   still-   sigma = 0, n = 10 to 10,000: where greedy stalls (stall_steps 200 decides).
# Budget rule: no budget decides an answer. Every perturbed point's max_steps is 3 x the
# largest count the pilot (seed 7, 10 runs per point, docs/convergence-law.md) saw there,
# rounded up to a thousand (at least 1,000); a held-back point's is 3 x the pilot law's
# prediction, rounded up. stall_steps = max_steps + 1, so no perturbed run stops as stalled.
# A run that still hits its budget is censored (Kaplan-Meier medians), and the claim
# scaling.converged fails on it. The seed (22) is not the pilot's: the study re-measures.
# Result (docs/convergence-law.md): over n = 10 to 1,000 and sigma = 0.02 to 0.2, steps to
# converge = 0.599 n^1.106 sigma^-1.947 (95 % bootstrap intervals of the exponents [1.098, 1.116]
# and [-1.966, -1.934]), actuation time = 2.56 n^0.584 sigma^-0.961 ([0.572, 0.595], [-0.969,
# -0.926]), every fit point within 15 % of its law; past sigma = 3 both stop falling and the
# time is least there (no sigma in between minimises it); with sigma = 0 every run stalls at
# the least reachable objective, which keeps 70 % of V0 at n = 10 and 99.97 % at n = 10,000.
experiment: scaling
description: The convergence law of greedy with thrust perturbations in swarm size n and sigma
seed: 22
repetitions: 10
swarm:
  n: 10
  positions: {sample: sphere, radius: 5}
  thrust: {sample: positive-octant}
goal:
  kind: origin
controller:
  kind: greedy
  solver: exact
  tol: 0.5
  max_steps: 1000
  stall_steps: 1001
noise:
  thrust_sigma: 0.1
record:
  trajectories: false
  rerun: none
variants:
  # fit
  fit-n10-s0.02: {swarm: {n: 10}, controller: {tol: 0.5, max_steps: 46000, stall_steps: 46001}, noise: {thrust_sigma: 0.02}}
  fit-n10-s0.05: {swarm: {n: 10}, controller: {tol: 0.5, max_steps: 9000, stall_steps: 9001}, noise: {thrust_sigma: 0.05}}
  fit-n10-s0.1: {swarm: {n: 10}, controller: {tol: 0.5, max_steps: 2000, stall_steps: 2001}, noise: {thrust_sigma: 0.1}}
  fit-n10-s0.2: {swarm: {n: 10}, controller: {tol: 0.5, max_steps: 1000, stall_steps: 1001}, noise: {thrust_sigma: 0.2}}
  fit-n30-s0.02: {swarm: {n: 30}, controller: {tol: 1.5, max_steps: 185000, stall_steps: 185001}, noise: {thrust_sigma: 0.02}}
  fit-n30-s0.05: {swarm: {n: 30}, controller: {tol: 1.5, max_steps: 30000, stall_steps: 30001}, noise: {thrust_sigma: 0.05}}
  fit-n30-s0.1: {swarm: {n: 30}, controller: {tol: 1.5, max_steps: 8000, stall_steps: 8001}, noise: {thrust_sigma: 0.1}}
  fit-n30-s0.2: {swarm: {n: 30}, controller: {tol: 1.5, max_steps: 3000, stall_steps: 3001}, noise: {thrust_sigma: 0.2}}
  fit-n100-s0.05: {swarm: {n: 100}, controller: {tol: 5.0, max_steps: 108000, stall_steps: 108001}, noise: {thrust_sigma: 0.05}}
  fit-n100-s0.1: {swarm: {n: 100}, controller: {tol: 5.0, max_steps: 28000, stall_steps: 28001}, noise: {thrust_sigma: 0.1}}
  fit-n100-s0.2: {swarm: {n: 100}, controller: {tol: 5.0, max_steps: 8000, stall_steps: 8001}, noise: {thrust_sigma: 0.2}}
  fit-n300-s0.1: {swarm: {n: 300}, controller: {tol: 15.0, max_steps: 84000, stall_steps: 84001}, noise: {thrust_sigma: 0.1}}
  fit-n300-s0.2: {swarm: {n: 300}, controller: {tol: 15.0, max_steps: 23000, stall_steps: 23001}, noise: {thrust_sigma: 0.2}}
  fit-n1000-s0.2: {swarm: {n: 1000}, controller: {tol: 50.0, max_steps: 75000, stall_steps: 75001}, noise: {thrust_sigma: 0.2}}
  # flat
  flat-n10-s0.5: {swarm: {n: 10}, controller: {tol: 0.5, max_steps: 1000, stall_steps: 1001}, noise: {thrust_sigma: 0.5}}
  flat-n10-s1: {swarm: {n: 10}, controller: {tol: 0.5, max_steps: 1000, stall_steps: 1001}, noise: {thrust_sigma: 1}}
  flat-n10-s3: {swarm: {n: 10}, controller: {tol: 0.5, max_steps: 1000, stall_steps: 1001}, noise: {thrust_sigma: 3}}
  flat-n10-s10: {swarm: {n: 10}, controller: {tol: 0.5, max_steps: 1000, stall_steps: 1001}, noise: {thrust_sigma: 10}}
  flat-n30-s0.5: {swarm: {n: 30}, controller: {tol: 1.5, max_steps: 1000, stall_steps: 1001}, noise: {thrust_sigma: 0.5}}
  flat-n30-s1: {swarm: {n: 30}, controller: {tol: 1.5, max_steps: 1000, stall_steps: 1001}, noise: {thrust_sigma: 1}}
  flat-n30-s3: {swarm: {n: 30}, controller: {tol: 1.5, max_steps: 1000, stall_steps: 1001}, noise: {thrust_sigma: 3}}
  flat-n100-s0.5: {swarm: {n: 100}, controller: {tol: 5.0, max_steps: 2000, stall_steps: 2001}, noise: {thrust_sigma: 0.5}}
  flat-n100-s1: {swarm: {n: 100}, controller: {tol: 5.0, max_steps: 2000, stall_steps: 2001}, noise: {thrust_sigma: 1}}
  flat-n100-s3: {swarm: {n: 100}, controller: {tol: 5.0, max_steps: 1000, stall_steps: 1001}, noise: {thrust_sigma: 3}}
  flat-n100-s10: {swarm: {n: 100}, controller: {tol: 5.0, max_steps: 1000, stall_steps: 1001}, noise: {thrust_sigma: 10}}
  flat-n300-s0.5: {swarm: {n: 300}, controller: {tol: 15.0, max_steps: 6000, stall_steps: 6001}, noise: {thrust_sigma: 0.5}}
  flat-n300-s1: {swarm: {n: 300}, controller: {tol: 15.0, max_steps: 4000, stall_steps: 4001}, noise: {thrust_sigma: 1}}
  flat-n300-s3: {swarm: {n: 300}, controller: {tol: 15.0, max_steps: 3000, stall_steps: 3001}, noise: {thrust_sigma: 3}}
  flat-n1000-s0.5: {swarm: {n: 1000}, controller: {tol: 50.0, max_steps: 18000, stall_steps: 18001}, noise: {thrust_sigma: 0.5}}
  flat-n1000-s1: {swarm: {n: 1000}, controller: {tol: 50.0, max_steps: 12000, stall_steps: 12001}, noise: {thrust_sigma: 1}}
  flat-n1000-s3: {swarm: {n: 1000}, controller: {tol: 50.0, max_steps: 10000, stall_steps: 10001}, noise: {thrust_sigma: 3}}
  flat-n1000-s10: {swarm: {n: 1000}, controller: {tol: 50.0, max_steps: 10000, stall_steps: 10001}, noise: {thrust_sigma: 10}}
  flat-n3000-s1: {swarm: {n: 3000}, controller: {tol: 150.0, max_steps: 34000, stall_steps: 34001}, noise: {thrust_sigma: 1}}
  flat-n3000-s3: {swarm: {n: 3000}, controller: {tol: 150.0, max_steps: 29000, stall_steps: 29001}, noise: {thrust_sigma: 3}}
  # heldout
  heldout-n50-s0.04: {swarm: {n: 50}, controller: {tol: 2.5, max_steps: 73000, stall_steps: 73001}, noise: {thrust_sigma: 0.04}}  # pilot law 24235 steps
  heldout-n200-s0.15: {swarm: {n: 200}, controller: {tol: 10.0, max_steps: 26000, stall_steps: 26001}, noise: {thrust_sigma: 0.15}}  # pilot law 8445 steps
  heldout-n500-s0.18: {swarm: {n: 500}, controller: {tol: 25.0, max_steps: 49000, stall_steps: 49001}, noise: {thrust_sigma: 0.18}}  # pilot law 16152 steps
  # still
  still-n10: {swarm: {n: 10}, controller: {tol: 0.5, max_steps: 5000, stall_steps: 200}, noise: {thrust_sigma: 0}}
  still-n30: {swarm: {n: 30}, controller: {tol: 1.5, max_steps: 5000, stall_steps: 200}, noise: {thrust_sigma: 0}}
  still-n100: {swarm: {n: 100}, controller: {tol: 5.0, max_steps: 5000, stall_steps: 200}, noise: {thrust_sigma: 0}}
  still-n300: {swarm: {n: 300}, controller: {tol: 15.0, max_steps: 5000, stall_steps: 200}, noise: {thrust_sigma: 0}}
  still-n1000: {swarm: {n: 1000}, controller: {tol: 50.0, max_steps: 5000, stall_steps: 200}, noise: {thrust_sigma: 0}}
  still-n3000: {swarm: {n: 3000}, controller: {tol: 150.0, max_steps: 5000, stall_steps: 200}, noise: {thrust_sigma: 0}}
  still-n10000: {swarm: {n: 10000}, controller: {tol: 500.0, max_steps: 5000, stall_steps: 200}, noise: {thrust_sigma: 0}}
