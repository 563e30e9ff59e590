"""The objective floor (least V any command sequence reaches) and `swarmctl analyze`."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import EXPERIMENTS, invoke, run_controller

from swarmctl.control.feedback import Greedy
from swarmctl.core.goals import Goal
from swarmctl.core.swarm import SwarmState
from swarmctl.sim.stop import StopRule
from swarmctl.theory.assessment import analyze
from swarmctl.theory.reachability import objective_floor


def swarm(n: int, seed: int, dim: int = 3) -> SwarmState:
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, dim))
    return SwarmState.create(rng.normal(size=(n, dim)) * 5, v / np.linalg.norm(v, axis=1, keepdims=True))


@pytest.mark.parametrize("n", [1, 2, 3])
def test_up_to_three_agents_reach_any_goal(n):
    state = swarm(n, seed=n)
    goal = Goal.points(np.random.default_rng(9).normal(size=(n, 3)))
    floor, S = objective_floor(state, goal)
    assert floor == pytest.approx(0.0, abs=1e-20)
    # S really takes every agent to its goal
    np.testing.assert_allclose(state.positions + state.thrust @ S.T, goal.markers, atol=1e-10)


@pytest.mark.parametrize("seed", range(3))
def test_greedy_stalls_at_the_floor_with_four_agents(seed):
    state = swarm(4, seed)
    goal = Goal.points(np.random.default_rng(seed + 10).normal(size=(4, 3)) * 2)
    floor, _ = objective_floor(state, goal)
    assert floor > 0.1
    result = run_controller(state, goal, Greedy(),
                            StopRule(tol=1e-9, max_steps=100000, stall_steps=200, stall_rtol=1e-12), rng=0)
    assert result.status == "stalled"
    assert result.final_objective == pytest.approx(floor, rel=1e-5)


def test_meetings_are_reachable_up_to_four_agents():
    assert objective_floor(swarm(4, 1), Goal.meet_mean(4))[0] == pytest.approx(0, abs=1e-18)
    assert objective_floor(swarm(5, 1), Goal.meet_mean(5))[0] > 0.1


def test_planar_floor_uses_scaled_rotations_only():
    state = swarm(2, 3, dim=2)
    assert objective_floor(state, Goal.meet_agent(2, 1, dim=2))[0] == pytest.approx(0, abs=1e-18)
    # two planar agents to two arbitrary goals: only 2 DOF, generally unreachable
    assert objective_floor(state, Goal.points(np.ones((2, 2))))[0] > 1e-3


def test_analyze_report():
    report = analyze(swarm(4, 1), Goal.meet_mean(4))
    assert report["controllable_dof"] == report["rv_rank"] == 9
    assert report["goal_equations"] == 9  # the centering projection of 4 agents has rank 9
    assert report["reachable"] and len(report["meeting_point"]) == 3
    planar = analyze(swarm(5, 2, dim=2), Goal.meet_mean(5, dim=2))
    assert len(planar["pairwise_meetings"]) == 10 and planar["controllable_dof"] == 2


def test_analyze_command(tmp_path):
    result = invoke("analyze", EXPERIMENTS / "meet_mean.yaml", "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)["meet_mean"]
    assert report["reachable"] and "meeting_point" in report
    text = invoke("analyze", EXPERIMENTS / "perturbation.yaml")
    assert text.exit_code == 0
    assert "not reachable by any command sequence" in text.stdout and "controllable position DOF: 9" in text.stdout
    bad = invoke("analyze", EXPERIMENTS / "meet_mean.yaml", "swarm.n=-1")
    assert bad.exit_code == 2 and "swarm.n" in bad.stderr
