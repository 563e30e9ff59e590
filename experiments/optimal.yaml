# Beyond the paper (docs/minimum-time.md): the time-optimal open loop. Three agents with
# independent thrusts reach any goals in T* = s1 + s2 - sign(det S) s3 with at most three
# segments (closed form, S = (Xhat - X) V^-1); any other linear goal is an SDP over
# conv SO(3) with at most four segments; two agents meet fastest in |x1 - x2| / |v1 - v2|.
# Every plan is executed by the simulator before it is accepted; the runs table reports
# optimal_time (T*), segments, solver_status, plan_duration (actuation time of the plan), plan_seconds (compute time) and residual.
experiment: optimal
description: Time-optimal open loop (closed form, SDP, two-agent meeting, closest mode), beyond the paper
seed: 1
swarm:
  n: 3
  positions: {sample: normal, scale: 5}   # reference code: randn * 5
  thrust: {sample: sphere}
goal:
  kind: points
  targets: {sample: normal, scale: 2}     # reference code: randn * 2
controller:
  kind: optimal
  mode: exact
  solver: CLARABEL
  tol: 1e-12
variants:
  three_points: {}                                                # closed form, <= 3 segments
  three_points_octant: {swarm: {thrust: {sample: positive-octant}}}  # the reference's thrusts
  two_points: {swarm: {n: 2}}                                     # 6 equations on S: SDP
  two_points_scs: {swarm: {n: 2}, controller: {solver: SCS}}
  two_meet: {swarm: {n: 2}, goal: {kind: mean}}                   # |x1 - x2| / |v1 - v2|, one segment
  pair_of_five: {swarm: {n: 5}, goal: {kind: pair, agents: [1, 3]}}  # the same for two of five
  three_meet: {goal: {kind: mean}}                                # SDP
  four_meet: {swarm: {n: 4}, goal: {kind: mean}}                  # eq. 26's point, closed form
  four_chase: {swarm: {n: 4}, goal: {kind: agent, agent: 3}}      # the same point, closed form
  six_planes:                                                     # per-coordinate targets: SDP
    swarm: {n: 6}
    goal:
      kind: coordinates
      targets:
        - {agent: 0, axis: x}
        - {agent: 1, axis: x}
        - {agent: 2, axis: x}
        - {agent: 3, axis: y}
        - {agent: 4, axis: y}
        - {agent: 5, axis: y}
  four_points: {swarm: {n: 4}}                                    # unreachable: infeasible, with the residual
  four_points_closest: {swarm: {n: 4}, controller: {mode: closest, tol: 1e-6}}  # least residual, then least time
