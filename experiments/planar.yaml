# Paper section II: the planar model. Two planar agents have exactly one meeting
# point (corrected eq. 3, see `swarmctl analyze experiments/planar.yaml`); greedy
# feedback with the "meet agent 1" goal takes them there. A one-agent variant steers
# a single planar agent to a goal.
experiment: planar
description: Planar swarm (paper section II) - two agents meet, one agent is steered
seed: 1
swarm:
  n: 2
  dim: 2
  positions: {sample: normal, scale: 5}
  thrust: {sample: sphere}
goal:
  kind: agent
  agent: 1
controller:
  kind: greedy
  tol: 1e-10
  max_steps: 20000
variants:
  meet: {}
  steer_one:
    swarm: {n: 1}
    goal: {kind: points, targets: [[3.0, -2.0]]}
    controller: {kind: steer, tol: 1e-12}
