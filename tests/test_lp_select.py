"""Feedback over LP-selected rotations (reference ClosedloopLP.m, paper Fig. 7b (ii))."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import reference_problem as problem  # (seed, n=3): sphere thrusts, starts randn * 5, goals randn * 2
from helpers import run_controller

from swarmctl.control.lp_select import LPSelect
from swarmctl.core.goals import Goal
from swarmctl.core.rotation_sampling import sample_rotations
from swarmctl.core.swarm import SwarmState
from swarmctl.io.tables import METRICS
from swarmctl.sim.loop import StopRule
from swarmctl.theory.lp import TimeLP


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
        assert set(result.metrics) == {"lp_solves", "plan_seconds"} <= set(METRICS)
        assert result.metrics["plan_seconds"] > 0.0
        solves.append(result.metrics["lp_solves"])
    assert max(solves) > 1  # the set was refreshed when its best step fell below min_step


def test_the_first_lp_is_the_open_loop_one_over_201_chain_rotations():
    state, goal = problem(1)
    controller = LPSelect()
    controller.reset(state, goal, np.random.default_rng(0))
    assert controller.lp_solves == 1 and controller.lp.columns == 201
    candidates = sample_rotations("chain", 201, np.random.default_rng(0))  # the same draw
    open_loop = TimeLP(goal.rows, 201).solve_goal(goal, state.positions, state.thrust, candidates)
    np.testing.assert_array_equal(controller.selected, candidates[open_loop.support])


def test_a_short_best_step_resolves_over_51_fresh_chain_rotations():
    state, goal = problem(1)
    controller = LPSelect.of(min_step=1e300)  # every step is short: re-solve at every step
    controller.reset(state, goal, np.random.default_rng(0))
    controller(state, goal)
    assert controller.lp_solves == 2 and controller.lp.columns == 51
    # Each step re-solves at most max_resolves times, and stops once the LP's whole plan
    # is shorter than min_step.
    result = run(0, LPSelect.of(min_step=0.5, max_resolves=3), max_steps=100)
    assert 1 < result.metrics["lp_solves"] <= 1 + 3 * result.steps


def test_each_step_holds_the_selected_rotation_with_the_largest_step():
    state, goal = problem(1)
    controller = LPSelect()
    controller.reset(state, goal, np.random.default_rng(0))
    (hold,) = controller(state, goal)
    R = hold.orientation
    assert 1 <= len(controller.selected) <= 9  # the LP's non-zero durations
    taus = [goal.optimal_step(state.positions, state.world_thrust(S)) for S in controller.selected]
    assert hold.duration == pytest.approx(max(taus), rel=1e-12)
    assert hold.duration >= controller.config.min_step
    assert min(np.abs(R - S).max() for S in controller.selected) <= 1e-12


def test_highs_and_cvxpy_select_the_same_rotations(built_cvxpy_problems):
    built = built_cvxpy_problems
    fast = run(0, LPSelect(), max_steps=60)
    assert fast.metrics["lp_solves"] > 1 and not built  # HiGHS directly, no cvxpy problem
    reference = run(0, LPSelect.of(lp_solver="CLARABEL"), max_steps=60)
    again = run(0, LPSelect.of(lp_solver="CLARABEL"), max_steps=60)
    assert len(built) == 2  # one cvxpy problem per shape (201 and 51 columns) for every run and re-solve
    assert fast.steps == reference.steps and fast.metrics["lp_solves"] == reference.metrics["lp_solves"]
    np.testing.assert_allclose(fast.positions, reference.positions, rtol=0, atol=1e-9)
    assert np.array_equal(reference.positions, again.positions)


def test_same_seed_gives_identical_runs():
    first, second = run(2, max_steps=80), run(2, max_steps=80)
    for name in ("time", "objective", "duration", "orientation", "positions", "world_thrust"):
        assert np.array_equal(getattr(first, name), getattr(second, name)), name
    wall_clock = {"plan_seconds"}  # compute time, not a result
    assert {k: v for k, v in first.metrics.items() if k not in wall_clock} == \
        {k: v for k, v in second.metrics.items() if k not in wall_clock}
    assert first.status == second.status
    other = run(2, max_steps=80, controller=LPSelect.of(sampler="euler-xyx"))
    assert not np.array_equal(first.positions, other.positions)


def test_infeasible_lp_falls_back_to_all_candidates_and_still_moves():
    controller = LPSelect()
    result = run(3, controller, n=5, max_steps=40)  # 15 equations > 9 DOF: every LP is infeasible
    assert controller.fallbacks == controller.lp_solves > 1
    assert len(controller.selected) == controller.config.candidates  # the last re-solve's whole chain
    assert non_increasing(result.objective)
    assert result.final_objective < 0.9 * result.initial_objective


def test_rejects_bad_arguments_and_planar_swarms():
    with pytest.raises(ValueError, match=r"sampler\n.*'euler-xyx'"):
        LPSelect.of(sampler="grid")
    with pytest.raises(ValueError, match="candidates"):
        LPSelect.of(candidates=0)
    with pytest.raises(ValueError, match="first_candidates"):
        LPSelect.of(first_candidates=2.5)
    with pytest.raises(ValueError, match=r"lp_solver\n.*'HIGHS' or 'CLARABEL'.*'GUROBI'"):
        LPSelect.of(lp_solver="GUROBI")
    with pytest.raises(ValueError, match="min_step"):
        LPSelect.of(min_step=-1.0)
    with pytest.raises(ValueError, match="max_resolves"):
        LPSelect.of(max_resolves=0)
    planar = SwarmState.create(np.zeros((2, 2)), np.eye(2))
    with pytest.raises(ValueError, match="3D"):
        LPSelect().reset(planar, Goal.origin(2, dim=2), np.random.default_rng(0))
