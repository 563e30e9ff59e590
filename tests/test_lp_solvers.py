"""The LP's two back ends agree (HiGHS' simplex directly, cvxpy + Clarabel), and the process-wide problem cache."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from helpers import reference_problem as problem  # (seed, n, thrust="sphere"): starts randn * 5, goals randn * 2
from helpers import run_controller as run

from swarmctl.control import compiled
from swarmctl.control.lp_plan import LPPlan
from swarmctl.core import sampling
from swarmctl.core.goals import Goal
from swarmctl.core.rotation_sampling import sample_rotations
from swarmctl.core.swarm import SwarmState
from swarmctl.theory.linalg import SOLVER_STATUSES, matrix_rank
from swarmctl.theory.lp import TimeLP
from swarmctl.theory.reachability import rv_matrix


def goal_matrix(goal, thrust, R):
    return goal.C @ rv_matrix(thrust, R)


def cases():
    """Seeded LPs of the shapes the controllers solve: points (9 x 51, 6 x 201), a coordinate mask,
    a rank-deficient centering goal (12 rows of rank 9) and an infeasible one (15 equations > 9 DOF)."""
    rng = np.random.default_rng(7)
    for seed in range(8):
        state, goal = problem(seed, 3, "sphere" if seed % 2 else "positive-octant")
        yield f"points3-{seed}", goal, state, sample_rotations("chain", 51, rng)
    state, goal = problem(20, 2)
    yield "points2", goal, state, sample_rotations("euler-xyx", 201, rng)
    state, _ = problem(21, 3)
    yield "coordinates", Goal.coordinates(3, [(0, 0, 1.0), (1, 1, -2.0), (2, 2, 0.5), (0, 2, 3.0)]), state, \
        sample_rotations("haar", 51, rng)
    x0, V = 5.0 * rng.standard_normal((4, 3)), sampling.positive_octant(rng, 4, 3)
    yield "meet_mean4", Goal.meet_mean(4), SwarmState.create(x0, V), sample_rotations("euler-xyx", 400, rng)
    state, goal = problem(22, 5)
    yield "points5", goal, state, sample_rotations("chain", 51, rng)


CASES = list(cases())


@pytest.mark.parametrize("name, goal, state, R", CASES, ids=[c[0] for c in CASES])
def test_highs_and_clarabel_give_the_same_optimal_time(name, goal, state, R):
    shape = (goal.rows, len(R))
    highs = TimeLP(*shape, solver="HIGHS").solve_goal(goal, state.positions, state.thrust, R)
    clarabel = TimeLP(*shape).solve_goal(goal, state.positions, state.thrust, R)
    assert highs.status == clarabel.status, (highs.message, clarabel.message)
    if name == "points5":
        assert highs.status == "infeasible" and "15 independent position equations" in highs.message
        return
    assert highs.status == "optimal", highs.message
    assert highs.total_time == pytest.approx(clarabel.total_time, rel=1e-7)
    M, b = goal_matrix(goal, state.thrust, R), goal.error(state.positions)
    t = highs.durations
    assert t.min() >= 0.0
    assert np.linalg.norm(M @ t - b) <= 1e-11 * np.linalg.norm(b)
    assert highs.residual == pytest.approx(np.linalg.norm(M @ t - b), abs=1e-12)
    # A vertex: its durations use independent columns, at most rank(C R_v) <= 9 of them.
    assert highs.segments == matrix_rank(M[:, highs.support]) <= matrix_rank(M)


def test_highs_solves_tiny_right_hand_sides_to_relative_accuracy():
    # Near the goal |d - C x| is tiny; HiGHS' tolerances are absolute, so TimeLP scales b to unit norm.
    state, goal = problem(3, 3)
    R = sample_rotations("chain", 51, np.random.default_rng(0))
    M, b = goal_matrix(goal, state.thrust, R), goal.error(state.positions)
    lp = TimeLP(9, 51, solver="HIGHS")
    full = lp.solve(M, b)
    for scale in (1e-6, 1e-10):
        small = lp.solve(M, scale * b)
        assert small.status == "optimal"
        assert small.total_time == pytest.approx(scale * full.total_time, rel=1e-10)
        np.testing.assert_array_equal(small.support, full.support)


def test_highs_statuses_are_data():
    R = np.eye(3)[None]
    v = np.array([[1.0, 0.0, 0.0]])
    back = TimeLP(3, 1, solver="HIGHS").solve(rv_matrix(v, R), -v[0])  # only forward, asked to go back
    assert back.status == "infeasible" and back.durations is None
    assert "do not positively span" in back.message
    out = TimeLP(3, 1, solver="HIGHS").solve(rv_matrix(v, R), np.array([0.0, 1.0, 0.0]))
    assert out.status == "infeasible" and "rank(C R_v) = 1 < rank([C R_v | d - C x0]) = 2" in out.message
    state, goal = problem(0, 3)
    R = sample_rotations("chain", 51, np.random.default_rng(0))
    stopped = TimeLP(9, 51, solver="HIGHS", simplex_iteration_limit=0).solve_goal(
        goal, state.positions, state.thrust, R)
    assert stopped.status == "solver_error" and stopped.status in SOLVER_STATUSES
    assert "HIGHS stopped with status" in stopped.message and stopped.durations is None
    at_goal = TimeLP(9, 51, solver="HIGHS").solve(np.ones((9, 51)), np.zeros(9))
    assert at_goal.status == "optimal" and at_goal.total_time == 0.0


def test_highs_failure_is_data(monkeypatch):
    lp = TimeLP(9, 51, solver="HIGHS")

    def fail(*args):
        raise RuntimeError("simulated HiGHS failure")

    monkeypatch.setattr(lp._highs, "run", fail)
    state, goal = problem(0, 3)
    solution = lp.solve_goal(goal, state.positions, state.thrust,
                             sample_rotations("chain", 51, np.random.default_rng(0)))
    assert solution.status == "solver_error" and "simulated HiGHS failure" in solution.message


def test_bad_highs_option_is_rejected():
    with pytest.raises(ValueError, match=r"HiGHS option.*no_such_option"):
        TimeLP(9, 51, solver="HIGHS", no_such_option=1)


def test_highs_builds_no_cvxpy_problem(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("cvxpy problem built")

    monkeypatch.setattr(cp, "Problem", refuse)
    lp = TimeLP(9, 51, solver="HIGHS")
    state, goal = problem(1, 3)
    assert lp.problem is None
    assert lp.solve_goal(goal, state.positions, state.thrust,
                         sample_rotations("chain", 51, np.random.default_rng(1))).ok


# --- the process-wide cache ----------------------------------------------------------


def test_runs_share_one_compiled_lp_and_get_the_same_plans(built_cvxpy_problems, monkeypatch):
    state, goal = problem(2, 3)
    built = built_cvxpy_problems
    first = LPPlan.of(rotations=120)
    a = run(state, goal, first, rng=5)
    second = LPPlan.of(rotations=120)  # a new controller per run, as the experiment builds them
    b = run(state, goal, second, rng=5)
    lps = [p for p in built if p is first.lp.problem]
    assert len(lps) == 1 and second.lp is first.lp  # one compiled LP for both runs
    assert np.array_equal(a.positions, b.positions) and a.metrics["plan_duration"] == b.metrics["plan_duration"]
    # ... and the same plan as a problem compiled for this run alone.
    monkeypatch.undo()
    unshared = TimeLP(goal.rows, 120).solve_goal(goal, state.positions, state.thrust, first.candidates)
    np.testing.assert_array_equal(unshared.durations, first.solution.durations)


def test_cache_is_keyed_by_shape_and_solver():
    assert compiled.time_lp(9, 51, "HIGHS") is compiled.time_lp(9, 51, "HIGHS")
    assert compiled.time_lp(9, 51, "HIGHS") is not compiled.time_lp(9, 52, "HIGHS")
    assert compiled.time_lp(9, 51, "HIGHS") is not compiled.time_lp(9, 51, "CLARABEL")
    assert compiled.time_sdp() is compiled.time_sdp() is not compiled.time_sdp("SCS")


def test_each_thread_has_its_own_problems():
    from concurrent.futures import ThreadPoolExecutor

    here = compiled.time_lp(9, 51, "HIGHS")
    with ThreadPoolExecutor(1) as pool:
        there = pool.submit(compiled.time_lp, 9, 51, "HIGHS").result()
    assert there is not here
