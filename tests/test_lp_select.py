"""Feedback over LP-selected rotations (reference ClosedloopLP.m, paper Fig. 7b (ii))."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from helpers import reference_problem as problem  # (seed, n=3): sphere thrusts, starts randn * 5, goals randn * 2
from helpers import run_controller

from swarmctl.control.lp_select import LPSelect
from swarmctl.core.goals import Goal
from swarmctl.core.swarm import SwarmState
from swarmctl.io.tables import METRICS
from swarmctl.sim.loop import StopRule


def run(seed, controller=None, n=3, max_steps=300):
    state, goal = problem(seed, n)
    controller = controller or LPSelect()
    stop = StopRule(tol=1e-6, max_steps=max_steps, stall_steps=max_steps)
    return run_controller(state, goal, controller, stop, rng=seed + 100)


def non_increasing(objective):
    return np.all(np.diff(objective) <= 1e-12 * max(1.0, objective[0]))


def test_three_agents_converge_with_non_increasing_objective():
    solves = []
    for seed in (0, 4, 8):
        result = run(seed)
        assert result.status == "converged", result.message
        assert result.steps <= 300
        assert result.final_objective <= 1e-6
        assert non_increasing(result.objective)
        assert set(result.metrics) == {"lp_solves"} <= set(METRICS)
        solves.append(result.metrics["lp_solves"])
    assert max(solves) > 1  # the set was refreshed when its best step fell below min_step


def test_each_step_holds_the_selected_rotation_with_the_largest_step():
    state, goal = problem(1)
    controller = LPSelect()
    controller.reset(state, goal, np.random.default_rng(0))
    rotate, translate = controller(state, goal)
    R = state.orientation @ rotate.matrix
    assert 1 <= len(controller.selected) <= 9  # the LP's non-zero durations
    taus = [goal.optimal_step(state.positions, state.world_thrust(S)) for S in controller.selected]
    assert translate.duration == pytest.approx(max(taus), rel=1e-12)
    assert translate.duration >= controller.min_step
    assert min(np.abs(R - S).max() for S in controller.selected) <= 1e-12


def test_one_cvxpy_problem_serves_every_resolve(monkeypatch):
    built = []

    class Counting(cp.Problem):
        def __init__(self, *args, **kwargs):
            built.append(self)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(cp, "Problem", Counting)
    controller = LPSelect()
    result = run(0, controller, max_steps=60)
    assert result.metrics["lp_solves"] > 1
    assert len(built) == 1 and controller.lp.problem is built[0]
    assert controller.lp.solves == result.metrics["lp_solves"]


def test_same_seed_gives_identical_runs():
    first, second = run(2, max_steps=80), run(2, max_steps=80)
    for name in ("time", "objective", "duration", "orientation", "positions", "world_thrust"):
        assert np.array_equal(getattr(first, name), getattr(second, name)), name
    assert first.metrics == second.metrics and first.status == second.status
    other = run(2, max_steps=80, controller=LPSelect(sampler="haar"))
    assert not np.array_equal(first.positions, other.positions)


def test_infeasible_lp_falls_back_to_all_candidates_and_still_moves():
    controller = LPSelect()
    result = run(3, controller, n=5, max_steps=40)  # 15 equations > 9 DOF: every LP is infeasible
    assert controller.fallbacks == controller.lp_solves >= 1
    assert len(controller.selected) == controller.candidates
    assert non_increasing(result.objective)
    assert result.final_objective < 0.9 * result.initial_objective


def test_rejects_bad_arguments_and_planar_swarms():
    with pytest.raises(ValueError, match=r"kind.*'euler-xyx'"):
        LPSelect(sampler="grid")
    with pytest.raises(ValueError, match="candidates"):
        LPSelect(candidates=0)
    with pytest.raises(ValueError, match="min_step"):
        LPSelect(min_step=-1.0)
    with pytest.raises(ValueError, match="max_resolves"):
        LPSelect(max_resolves=0)
    planar = SwarmState.create(np.zeros((2, 2)), np.eye(2))
    with pytest.raises(ValueError, match="3D"):
        LPSelect().reset(planar, Goal.origin(2, dim=2), np.random.default_rng(0))
