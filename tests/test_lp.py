"""Candidate rotation sets, the minimum-time LP (eq. 14, 27) and the open-loop LP planner."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from helpers import reference_problem as problem  # (seed, n, thrust="sphere"): starts randn * 5, goals randn * 2
from helpers import run_controller as run  # (state, goal, controller, stop=StopRule(), rng=0)

from swarmctl.control.lp_plan import LPPlan
from swarmctl.core import rotations, sampling
from swarmctl.core.goals import Goal
from swarmctl.core.rotation_sampling import ROTATION_SAMPLERS, sample_rotations
from swarmctl.core.swarm import SwarmState
from swarmctl.io.tables import METRICS
from swarmctl.theory.linalg import SOLVER_STATUSES
from swarmctl.theory.lp import TimeLP
from swarmctl.theory.reachability import rv_matrix, rv_rank

THRUSTS = ("positive-octant", "sphere")  # the reference's normalized rand, and uniform on the sphere


# --- rotation sets ------------------------------------------------------------------


@pytest.mark.parametrize("kind", ROTATION_SAMPLERS)
@pytest.mark.parametrize("count", [1, 2, 57])
def test_samplers_give_proper_rotations_deterministically(kind, count):
    R = sample_rotations(kind, count, np.random.default_rng(3))
    assert R.shape == (count, 3, 3)
    np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    assert np.array_equal(R, sample_rotations(kind, count, np.random.default_rng(3)))
    if count > 1:
        assert not np.allclose(R, sample_rotations(kind, count, np.random.default_rng(4)))


def test_euler_xyx_is_rx_ry_rx_of_the_drawn_angles():
    R = sample_rotations("euler-xyx", 30, np.random.default_rng(11))
    angles = np.random.default_rng(11).uniform(0.0, 2.0 * np.pi, size=(30, 3))  # the documented draw
    for Rj, (a, b, c) in zip(R, angles, strict=True):
        np.testing.assert_allclose(Rj, rotations.rx(a) @ rotations.ry(b) @ rotations.rx(c), atol=1e-12)


def test_chain_alternates_x_and_y_increments_from_the_identity():
    R = sample_rotations("chain", 201, np.random.default_rng(2))
    u = np.random.default_rng(2).uniform(0.0, 2.0 * np.pi, size=200)  # the documented draw
    np.testing.assert_array_equal(R[0], np.eye(3))
    for j in range(200):
        step = rotations.rx(u[j]) if j % 2 == 0 else rotations.ry(u[j])
        np.testing.assert_allclose(R[j].T @ R[j + 1], step, atol=1e-12)


def test_haar_is_not_euler():
    # Uniform Euler angles are not uniform rotations: E[R_00^2] is 1/3 under Haar measure,
    # but R_00 = cos(b) for Rx(a) Ry(b) Rx(c), so 1/2 for uniform angles.
    haar = sample_rotations("haar", 20000, np.random.default_rng(0))[:, 0, 0]
    euler = sample_rotations("euler-xyx", 20000, np.random.default_rng(0))[:, 0, 0]
    assert np.mean(haar**2) == pytest.approx(1 / 3, abs=0.01)
    assert np.mean(euler**2) == pytest.approx(1 / 2, abs=0.01)


def test_sampler_rejects_unknown_kind_and_bad_count():
    with pytest.raises(ValueError, match=r"kind.*'euler-xyx', 'chain', 'haar'.*'xyz'"):
        sample_rotations("xyz", 3, np.random.default_rng(0))
    for count in (0, -2, 2.5):
        with pytest.raises(ValueError, match=r"count.*>= 1"):
            sample_rotations("haar", count, np.random.default_rng(0))


# --- R_v and the LP -------------------------------------------------------------------


def test_displacement_matrix_columns_and_rank():
    rng = np.random.default_rng(1)
    R = sample_rotations("haar", 40, rng)
    for n, expected in [(1, 3), (2, 6), (3, 9), (4, 9), (6, 9)]:
        V = sampling.sphere(rng, n, 3)
        A = rv_matrix(V, R)
        assert A.shape == (3 * n, 40)
        for j in (0, 17, 39):
            np.testing.assert_allclose(A[:, j], (V @ R[j].T).reshape(-1), atol=1e-15)
        assert rv_rank(V, R) == expected  # at most 9 controllable DOF (eq. 14)
    parallel = np.array([[1.0, 0, 0], [2.0, 0, 0], [0, 1.0, 0]])
    assert rv_rank(parallel, R) == 6  # dependent thrusts lose DOF


@pytest.mark.parametrize("thrust", THRUSTS)
@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lp_plan_reaches_the_goals(seed, n, thrust):
    state, goal = problem(seed, n, thrust)
    controller = LPPlan.of(rotations=200)
    result = run(state, goal, controller, rng=seed)
    solution = controller.solution
    assert solution.status == "optimal", solution.message
    M = goal.C @ rv_matrix(state.thrust, controller.candidates)
    b = goal.error(state.positions)
    t = solution.durations
    assert np.abs(M @ t - b).max() <= 1e-9 * max(1.0, np.abs(b).max())
    assert t.min() >= 0.0
    assert 1 <= solution.segments <= 3 * n
    assert solution.total_time == pytest.approx(t.sum(), rel=1e-12)
    # The interior-point optimum is no better than the polished vertex.
    assert solution.total_time <= controller.lp.problem.value * (1 + 1e-7)
    assert result.status == "converged", result.message
    assert result.steps == solution.segments
    final = result.positions[-1]
    assert np.linalg.norm(final - goal.d.reshape(n, 3), axis=1).max() <= 1e-8
    assert result.total_time == pytest.approx(solution.total_time, rel=1e-12)
    metrics = result.metrics
    assert set(metrics) <= set(METRICS)
    assert metrics["solver_status"] == "optimal"
    assert metrics["segments"] == solution.segments
    assert metrics["plan_duration"] == solution.total_time
    assert metrics["lp_solves"] == 1
    assert metrics["controllable_dof"] == 3 * n
    assert metrics["residual"] <= 1e-8
    assert f"N_k = {solution.segments}" in result.message


@pytest.mark.parametrize("kind", ["chain", "haar"])
def test_other_samplers_reach_the_goals(kind):
    state, goal = problem(5, 3)
    result = run(state, goal, LPPlan.of(sampler=kind, rotations=201))
    assert result.status == "converged"
    assert result.metrics["residual"] <= 1e-8


@pytest.mark.parametrize("n", [4, 5])
def test_more_than_nine_equations_are_infeasible_data(n):
    state, goal = problem(7, n)
    result = run(state, goal, LPPlan())
    assert result.status == "infeasible"
    assert result.steps == 0
    assert f"{3 * n} independent position equations" in result.message
    assert "rank(R_v) = 9" in result.message and "eq. 14" in result.message
    assert result.metrics["solver_status"] == "infeasible"
    assert result.metrics["controllable_dof"] == 9
    assert result.metrics["segments"] == 0
    assert result.metrics["plan_duration"] is None
    assert result.metrics["residual"] == pytest.approx(np.linalg.norm(goal.error(state.positions)))


def meeting_point(x0, V):
    """Eq. (22-26): solve x_i + S v_i = p for the 9 entries of S and the point p."""
    n = len(x0)
    A = np.zeros((3 * n, 12))
    for i in range(n):
        A[3 * i:3 * i + 3, :9] = np.kron(np.eye(3), V[i])  # S v_i, S row-major
        A[3 * i:3 * i + 3, 9:] = -np.eye(3)
    return np.linalg.solve(A, -x0.reshape(-1))[9:]


@pytest.mark.parametrize("thrust", THRUSTS)
def test_four_agents_meet_at_the_eq_26_point(thrust):
    state, _ = problem(3, 4, thrust)
    goal = Goal.meet_mean(4)
    result = run(state, goal, LPPlan.of(sampler="haar", rotations=2000))
    assert result.status == "converged", result.message
    assert result.metrics["solver_status"] == "optimal"
    assert result.metrics["segments"] <= 9
    final = result.positions[-1]
    assert np.abs(final - final.mean(axis=0)).max() <= 1e-8
    np.testing.assert_allclose(final.mean(axis=0), meeting_point(state.positions, state.thrust), atol=1e-7)


def test_segment_order_changes_the_path_not_the_end():
    state, goal = problem(4, 3)
    solved = run(state, goal, LPPlan.of(order="solved"), rng=9)
    ordered = LPPlan.of(order="sorted")
    by_length = run(state, goal, ordered, rng=9)
    assert solved.steps == by_length.steps >= 3
    np.testing.assert_allclose(solved.positions[-1], by_length.positions[-1], atol=1e-9)
    assert not np.allclose(solved.positions[1:-1], by_length.positions[1:-1])
    assert np.all(np.diff(by_length.duration[1:]) <= 0)
    assert solved.total_time == pytest.approx(by_length.total_time, rel=1e-12)


def test_already_at_the_goal_is_an_empty_plan():
    state, _ = problem(0, 3)
    result = run(state, Goal.points(state.positions), LPPlan())
    assert result.status == "converged" and result.steps == 0
    assert result.metrics["segments"] == 0 and result.metrics["plan_duration"] == 0.0


def test_consistent_goal_outside_the_cone_is_infeasible_with_reason():
    R = np.eye(3)[None]
    v = np.array([[1.0, 0.0, 0.0]])
    solution = TimeLP(3, 1).solve(rv_matrix(v, R), -v[0])  # only forward, asked to go back
    assert solution.status == "infeasible"
    assert solution.durations is None
    assert "do not positively span" in solution.message


def test_out_of_span_goal_is_infeasible_with_reason():
    R = np.eye(3)[None]
    v = np.array([[1.0, 0.0, 0.0]])
    solution = TimeLP(3, 1).solve(rv_matrix(v, R), np.array([0.0, 1.0, 0.0]))
    assert solution.status == "infeasible"
    assert "rank(C R_v) = 1 < rank([C R_v | d - C x0]) = 2" in solution.message


def test_time_lp_checks_shapes():
    with pytest.raises(ValueError, match="M of shape"):
        TimeLP(3, 4).solve(np.zeros((3, 5)), np.zeros(3))
    with pytest.raises(ValueError, match="rows >= 1"):
        TimeLP(0, 4)


def test_solver_failure_is_data(monkeypatch):
    def fail(self, *args, **kwargs):
        raise cp.error.SolverError("simulated Clarabel failure")

    monkeypatch.setattr(cp.Problem, "solve", fail)
    state, goal = problem(0, 3)
    result = run(state, goal, LPPlan())
    assert result.status == "solver_error"
    assert "simulated Clarabel failure" in result.message
    assert result.steps == 0
    assert result.metrics["solver_status"] == "solver_error"

    monkeypatch.setattr(cp.Problem, "solve", lambda self, *a, **k: 1 / 0)  # any exception from a solver
    solution = TimeLP(9, 200).solve_goal(goal, state.positions, state.thrust,
                                         sample_rotations("haar", 200, np.random.default_rng(0)))
    assert solution.status == "solver_error" and "ZeroDivisionError" in solution.message
    assert solution.durations is None


@pytest.mark.parametrize("raw, expected", [
    ("infeasible_inaccurate", "infeasible"),
    ("unbounded", "unbounded"),
    ("user_limit", "solver_error"),
    (None, "solver_error"),
])
def test_solver_statuses_are_mapped(monkeypatch, raw, expected):
    def finish(self, *args, **kwargs):
        self._status = raw

    monkeypatch.setattr(cp.Problem, "solve", finish)
    state, goal = problem(0, 3)
    solution = TimeLP(9, 50).solve_goal(goal, state.positions, state.thrust,
                                        sample_rotations("haar", 50, np.random.default_rng(0)))
    assert solution.status == expected
    assert solution.status in SOLVER_STATUSES
    assert solution.durations is None and solution.message


def test_planner_rejects_bad_arguments_and_planar_swarms():
    with pytest.raises(ValueError, match=r"order\n.*'solved' or 'sorted'"):
        LPPlan.of(order="random")
    with pytest.raises(ValueError, match=r"sampler\n.*'haar'"):
        LPPlan.of(sampler="quaternion")
    with pytest.raises(ValueError, match="rotations"):
        LPPlan.of(rotations=0)
    planar = SwarmState.create(np.zeros((2, 2)), np.eye(2))
    with pytest.raises(ValueError, match="3D"):
        LPPlan().reset(planar, Goal.origin(2, dim=2), np.random.default_rng(0))


@pytest.mark.parametrize("seed", [10, 19])
def test_redundant_goal_equations_do_not_break_the_solver(seed):
    # Centering gives 12 equations of rank 9; on these draws Clarabel fails on the raw rows,
    # so TimeLP rotates them onto a basis of the range and zeroes the rest.
    rng = np.random.default_rng(seed)
    V = sampling.positive_octant(rng, 4, 3)
    R = sample_rotations("euler-xyx", 2000, rng)
    x0 = 5.0 * rng.standard_normal((4, 3))
    solution = TimeLP(12, 2000).solve_goal(Goal.meet_mean(4), x0, V, R)
    assert solution.status == "optimal", solution.message
    assert solution.residual <= 1e-9 and solution.segments <= 9
