"""The time-optimal open loop (docs/minimum-time.md): T*, the tetrahedron plan, the SDP,
two agents meeting, unreachable goals, and the LP measured against T*."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from helpers import reference_problem, run_controller
from scipy.spatial.transform import Rotation

from swarmctl import theory
from swarmctl.control.lp_plan import LPPlan
from swarmctl.control.playback import PlanPlayback
from swarmctl.control.time_optimal import OptimalPlan
from swarmctl.core.goals import Goal
from swarmctl.core.rotation_sampling import sample_rotations
from swarmctl.core.swarm import SwarmState
from swarmctl.io.tables import METRICS
from swarmctl.sim.stop import StopRule
from swarmctl.theory import planner
from swarmctl.theory.lp import TimeLP
from swarmctl.theory.meeting import fastest_meeting_time, four_agent_meeting_point
from swarmctl.theory.reachability import objective_floor

NS = (20, 50, 100, 200, 500, 1000, 5000)
SEEDS = range(20)
STOP = StopRule(tol=1e-12)  # every run here stops at V <= 1e-12


def executed(state, goal, plan):
    """Positions after the simulator played ``plan`` back from ``state``."""
    stop = StopRule(tol=0.0, max_steps=plan.segments + 1)
    return run_controller(state, goal, PlanPlayback().start(plan), stop, rng=0).positions[-1]


def problem(seed: int, n: int = 3, thrust: str | None = None):
    """Reference initial conditions (starts randn * 5, goals randn * 2) from seed 1000 + ``seed``, in a random
    start orientation; thrusts alternate between the reference's positive octant (ill-conditioned) and uniform
    on the sphere."""
    thrust = thrust or ("positive-octant" if seed % 2 else "sphere")
    return reference_problem(1000 + seed, n, thrust, random_orientation=True)


def run(state, goal, controller, seed=0):
    return run_controller(state, goal, controller, STOP, rng=seed)


def square_S(state, goal):
    """S with S v_i = xhat_i - x_i: (Xhat - X) V^-1 in the column convention."""
    E = goal.d.reshape(-1, 3) - state.positions
    return E.T @ np.linalg.inv(state.thrust.T)


def assert_proper(plan, max_segments):
    assert 0 <= plan.segments <= max_segments
    for R in plan.rotations:
        assert np.abs(R.T @ R - np.eye(3)).max() <= 1e-12
        assert abs(np.linalg.det(R) - 1.0) <= 1e-12
    assert np.all(plan.durations >= 0.0)


# --- quaternions and the formula ---------------------------------------------------------


def test_quaternion_map_is_scipys_rotation_scalar_last():
    A = theory.quaternion_map()
    rng = np.random.default_rng(0)
    for raw in rng.standard_normal((50, 4)):
        q = raw / np.linalg.norm(raw)
        R = theory.rotation_from_gram(np.outer(q, q))
        np.testing.assert_allclose(R, Rotation.from_quat(q).as_matrix(), atol=1e-15)  # scalar-last (x, y, z, w)
    np.testing.assert_array_equal(theory.rotation_from_gram(np.eye(4)), 0.0)  # A(I) = 0: tr Y is free
    assert np.array_equal(A, np.swapaxes(A, 2, 3))
    np.testing.assert_allclose(theory.rotation_from_gram(np.diag([0, 0, 0, 1.0])), np.eye(3))  # w = 1


def test_minimum_time_on_known_matrices():
    R = Rotation.random(rng=np.random.default_rng(1)).as_matrix()
    assert theory.minimum_time(2.5 * R) == pytest.approx(2.5, rel=1e-14)  # one rotation held 2.5
    assert theory.minimum_time(np.zeros((3, 3))) == 0.0
    assert theory.minimum_time(-np.eye(3)) == pytest.approx(3.0)  # -I = (sum of the three pi turns) / 3 * 3
    assert theory.minimum_time(np.diag([1.0, 0.0, 0.0])) == pytest.approx(1.0)  # (I + Rx(pi)) / 2, det 0
    assert theory.minimum_time(R @ np.diag([3.0, 2.0, -1.0])) == pytest.approx(6.0)  # det < 0: s1 + s2 + s3
    with pytest.raises(ValueError, match=r"S to have shape \(3, 3\)"):
        theory.minimum_time(np.eye(2))


def test_special_svd_gives_proper_factors():
    rng = np.random.default_rng(2)
    for _ in range(20):
        S = rng.standard_normal((3, 3))
        U, s, W = theory.special_svd(S)
        for Q in (U, W):
            assert abs(np.linalg.det(Q) - 1.0) <= 1e-12
        np.testing.assert_allclose(U @ np.diag(s) @ W.T, S, atol=1e-13)
        assert s[0] >= s[1] >= abs(s[2]) and np.sign(s[2]) == np.sign(np.linalg.det(S))


def test_random_rotation_sequences_never_beat_t_star():
    # 10^4 random plans of 1-12 segments: the total time is never below T* of what they realize.
    rng = np.random.default_rng(3)
    for k in range(1, 13):
        R = Rotation.random(834 * k, rng=rng).as_matrix().reshape(834, k, 3, 3)
        t = rng.exponential(size=(834, k)) * (rng.random((834, k)) < 0.8)
        S = np.einsum("pk,pkab->pab", t, R)
        T_star = np.array([theory.minimum_time(s) for s in S])
        assert np.all(T_star <= t.sum(axis=1) * (1 + 1e-12) + 1e-15)


def test_random_candidate_sets_in_the_lp_never_beat_t_star():
    # 1000 random candidate sets of N = 40 into the LP (fewer, larger sets than 10^4 of a few,
    # to keep the test fast), for one problem: no LP optimum is below T*.
    state, goal = problem(0)
    T_star = theory.minimum_time(square_S(state, goal))
    lp = TimeLP(9, 40)
    rng = np.random.default_rng(4)
    feasible = 0
    for _ in range(1000):
        solution = lp.solve_goal(goal, state.positions, state.thrust, sample_rotations("haar", 40, rng))
        if solution.ok:
            feasible += 1
            assert solution.total_time >= T_star * (1 - 1e-7)
    assert feasible >= 250


# --- the closed form ---------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_closed_form_plan_reaches_the_goal_in_t_star(seed):
    state, goal = problem(seed)
    S = square_S(state, goal)
    T = theory.minimum_time(S)
    s = np.linalg.svd(S, compute_uv=False)
    assert T == pytest.approx(s[0] + s[1] - np.sign(np.linalg.det(S)) * s[2], rel=1e-14)
    controller = OptimalPlan()
    result = run(state, goal, controller, seed)
    solution = controller.solution
    assert solution.status == "optimal" and solution.method == "closed_form", solution.message
    plan = solution.plan
    assert_proper(plan, 3)
    assert plan.total_time == pytest.approx(T, rel=1e-12)
    np.testing.assert_allclose(plan.integrated_rotation, S, atol=1e-11 * np.abs(S).max())
    assert result.status == "converged", result.message
    assert result.steps == plan.segments
    assert np.abs(result.positions[-1] - goal.d.reshape(3, 3)).max() <= 1e-8
    assert result.total_time == pytest.approx(T, rel=1e-12)
    metrics = result.metrics
    assert set(metrics) <= set(METRICS)
    assert metrics["solver_status"] == "optimal"
    assert metrics["optimal_time"] == pytest.approx(T, rel=1e-12)
    assert metrics["plan_duration"] == pytest.approx(T, rel=1e-12)
    assert metrics["segments"] == plan.segments
    assert metrics["residual"] <= 1e-8
    assert metrics["time_ratio"] == pytest.approx(1.0, abs=1e-12)
    assert "closed form" in result.message


def test_tetrahedron_plan_drops_empty_segments():
    R = Rotation.random(rng=np.random.default_rng(5)).as_matrix()
    plan = theory.tetrahedron_plan(4.0 * R)
    assert plan.segments == 1 and plan.total_time == pytest.approx(4.0)
    np.testing.assert_allclose(plan.rotations[0], R, atol=1e-14)
    assert theory.tetrahedron_plan(np.zeros((3, 3))).segments == 0


# --- T* against the paper's LP -----------------------------------------------------------


@pytest.fixture(scope="module")
def lps():
    return {N: TimeLP(9, N) for N in NS}


@pytest.mark.parametrize("seed", SEEDS)
def test_t_star_bounds_the_lp_for_every_n(seed, lps):
    state, goal = problem(seed)
    T_star = theory.minimum_time(square_S(state, goal))
    rng = np.random.default_rng(seed)
    totals = {}
    for N in NS:
        R = sample_rotations("euler-xyx", N, rng)
        solution = lps[N].solve_goal(goal, state.positions, state.thrust, R)
        if not solution.ok:  # a small candidate set may not positively span the goal
            assert N <= 50 and solution.status == "infeasible", solution.message
            continue
        totals[N] = solution.total_time
        assert solution.total_time >= T_star * (1 - 1e-7), (N, solution.total_time, T_star)
        # and exactly: whatever the LP realized, it took at least T* of that
        realized = np.einsum("j,jab->ab", solution.durations, R)
        assert theory.minimum_time(realized) <= solution.total_time * (1 + 1e-12)
    assert totals[5000] <= 1.01 * T_star, (totals[5000], T_star)


def test_lp_reports_optimal_time_and_ratio():
    state, goal = problem(6)
    result = run(state, goal, LPPlan.of(rotations=200))
    T_star = theory.minimum_time(square_S(state, goal))
    assert result.metrics["optimal_time"] == pytest.approx(T_star, rel=1e-12)
    assert result.metrics["time_ratio"] == pytest.approx(result.metrics["plan_duration"] / T_star, rel=1e-12)
    assert result.metrics["time_ratio"] >= 1.0 - 1e-9
    four, _ = problem(6, 4)
    infeasible = run(four, Goal.points(np.zeros((4, 3))), LPPlan())
    assert infeasible.status == "infeasible"
    assert infeasible.metrics["optimal_time"] is None and "time_ratio" not in infeasible.metrics


# --- the SDP -----------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(8))
def test_sdp_equals_the_closed_form_in_the_square_case(seed):
    state, goal = problem(seed)
    closed = theory.solve(state, goal)
    sdp = theory.solve(state, goal, method="sdp")
    assert sdp.status == "optimal" and sdp.method == "sdp", sdp.message
    assert sdp.optimal_time == pytest.approx(closed.optimal_time, rel=1e-6)
    assert_proper(sdp.plan, 4)
    assert sdp.plan.total_time == pytest.approx(sdp.optimal_time, rel=1e-6)
    assert sdp.residual <= theory.ACCEPT_RTOL * np.linalg.norm(goal.error(state.positions))
    end = executed(state, goal, sdp.plan)
    assert np.abs(end - goal.d.reshape(3, 3)).max() <= 1e-8


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("kind", ["mean", "agent"])
def test_four_agents_meet_at_the_eq_26_point_in_least_time(seed, kind):
    state, _ = problem(seed, 4, "sphere")
    goal = Goal.meet_mean(4) if kind == "mean" else Goal.meet_agent(4, 3)
    point = four_agent_meeting_point(state.positions, state.thrust)
    closed = theory.solve(state, goal)
    sdp = theory.solve(state, goal, method="sdp")
    assert closed.method == "closed_form" and sdp.method == "sdp", sdp.message
    assert sdp.optimal_time == pytest.approx(closed.optimal_time, rel=1e-6)
    for solution in (closed, sdp):
        assert_proper(solution.plan, 4 if solution is sdp else 3)
        end = executed(state, goal, solution.plan)
        np.testing.assert_allclose(end, np.broadcast_to(point, (4, 3)), atol=1e-8 * max(1, np.abs(point).max()))


@pytest.mark.parametrize("seed", range(6))
def test_two_agents_meet_in_the_distance_over_the_thrust_difference(seed):
    state, _ = problem(seed, 2)
    x1, x2 = state.positions
    v1, v2 = state.thrust
    expected = np.linalg.norm(x1 - x2) / np.linalg.norm(v1 - v2)
    assert expected == pytest.approx(fastest_meeting_time(x1, x2, v1, v2))
    goal = Goal.meet_mean(2)
    sdp = theory.solve(state, goal, method="sdp")
    assert sdp.status == "optimal" and sdp.optimal_time == pytest.approx(expected, rel=1e-6), sdp.message
    assert_proper(sdp.plan, 4)
    controller = OptimalPlan()
    result = run(state, goal, controller)
    solution = controller.solution
    assert solution.method == "two_agent" and solution.plan.segments == 1
    assert solution.optimal_time == pytest.approx(expected, rel=1e-14)
    assert result.status == "converged" and result.steps == 1
    end = result.positions[-1]
    assert np.linalg.norm(end[0] - end[1]) <= 1e-9 * max(1.0, np.linalg.norm(x1 - x2))
    circle = solution.circle
    np.testing.assert_allclose(circle.point, end[0], atol=1e-9)
    np.testing.assert_allclose(circle.normal, (x2 - x1) / np.linalg.norm(x2 - x1), atol=1e-14)
    assert np.linalg.norm(circle.point - circle.centre) == pytest.approx(circle.radius, rel=1e-9, abs=1e-12)
    assert abs((circle.point - circle.centre) @ circle.normal) <= 1e-9
    # every rotation about the axis x2 - x1 keeps the meeting in the same time: the circle
    R = solution.plan.rotations[0]
    for angle in np.linspace(0.3, 6.0, 7):
        R_phi = Rotation.from_rotvec(angle * circle.normal).as_matrix() @ R
        p1, p2 = x1 + expected * R_phi @ v1, x2 + expected * R_phi @ v2
        np.testing.assert_allclose(p1, p2, atol=1e-9)
        np.testing.assert_allclose(p1, circle.at(angle), atol=1e-9)
        # the documented rule: the least turn from the current orientation
        assert np.trace(state.orientation.T @ R_phi) <= np.trace(state.orientation.T @ R) + 1e-12


def test_a_pair_among_many_meets_in_the_two_agent_time():
    state, _ = problem(15, 5, "sphere")
    goal = Goal.meet_pair(5, 3, 1)
    x, v = state.positions, state.thrust
    expected = np.linalg.norm(x[3] - x[1]) / np.linalg.norm(v[3] - v[1])
    controller = OptimalPlan()
    result = run(state, goal, controller)
    solution = controller.solution
    assert solution.method == "two_agent" and solution.plan.segments == 1, solution.message
    assert solution.optimal_time == pytest.approx(expected, rel=1e-14)
    assert result.status == "converged" and result.metrics["residual"] <= 1e-9
    np.testing.assert_allclose(solution.circle.point, result.positions[-1][3], atol=1e-9)
    sdp = theory.solve(state, goal, method="sdp")
    assert sdp.optimal_time == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("case", ["two_points", "one_point", "three_meet", "planes", "dependent"])
def test_sdp_plans_general_linear_goals(case):
    state, goal = problem(7, 3, "sphere")
    if case == "two_points":
        state, goal = problem(7, 2, "sphere")
    elif case == "one_point":
        state, goal = problem(7, 1, "sphere")
    elif case == "three_meet":
        goal = Goal.meet_mean(3)
    elif case == "planes":
        state, _ = problem(7, 6, "sphere")
        goal = Goal.coordinates(6, [(i, i // 3, 0.5 * i) for i in range(6)])
    elif case == "dependent":  # agent 2 thrusts like agent 0; its goal is consistent with that
        V = state.thrust.copy()
        V[2] = V[0]
        targets = goal.d.reshape(3, 3).copy()
        targets[2] = state.positions[2] + targets[0] - state.positions[0]
        state, goal = SwarmState.create(state.positions, V, state.orientation), Goal.points(targets)
    controller = OptimalPlan()
    result = run(state, goal, controller)
    solution = controller.solution
    assert solution.status == "optimal", solution.message
    if case == "one_point":  # one vector equation S v = xhat - x: T* = |xhat - x| / |v|, one segment
        assert solution.method == "single_vector" and solution.plan.segments == 1
        e = goal.d - state.positions[0]
        assert solution.optimal_time == pytest.approx(np.linalg.norm(e) / np.linalg.norm(state.thrust[0]))
        sdp = theory.solve(state, goal, method="sdp")
        assert sdp.method == "sdp" and sdp.optimal_time == pytest.approx(solution.optimal_time, rel=1e-6)
    else:
        assert solution.method == "sdp", solution.message
    assert_proper(solution.plan, 4)
    assert solution.plan.total_time == pytest.approx(solution.optimal_time, rel=1e-6)
    assert result.status == "converged" and result.metrics["residual"] <= 1e-8
    # No LP over many rotations does better.
    R = sample_rotations("haar", 3000, np.random.default_rng(8))
    lp = TimeLP(goal.C.shape[0], 3000).solve_goal(goal, state.positions, state.thrust, R)
    assert lp.ok and lp.total_time >= solution.optimal_time * (1 - 1e-6)
    assert lp.total_time <= solution.optimal_time * 1.02


# --- unreachable and degenerate goals ------------------------------------------------------


def test_more_than_three_agents_are_infeasible_with_the_least_squares_residual():
    state, goal = problem(9, 5)
    floor = np.sqrt(2 * objective_floor(state, goal)[0])
    result = run(state, goal, OptimalPlan())
    assert result.status == "infeasible" and result.steps == 0
    assert "15 independent position equations" in result.message and "controls 9" in result.message
    assert f"{floor:.6g}" in result.message and "least-squares residual" in result.message
    assert result.metrics["solver_status"] == "infeasible"
    assert result.metrics["residual"] == pytest.approx(floor, rel=1e-9)
    assert result.metrics["segments"] == 0 and result.metrics["optimal_time"] is None


@pytest.mark.parametrize("n", [4, 5])
def test_closest_mode_reaches_the_least_residual_in_least_time(n):
    state, goal = problem(10, n)
    floor = np.sqrt(2 * objective_floor(state, goal)[0])
    controller = OptimalPlan.of(mode="closest")
    result = run(state, goal, controller)
    solution = controller.solution
    assert solution.status == "optimal" and solution.method == "closed_form", solution.message
    assert result.status == "done"  # the plan ran to its end above tol: nothing reaches lower
    assert result.metrics["residual"] == pytest.approx(floor, rel=1e-9)
    assert_proper(solution.plan, 3)
    # least time among the least-residual plans: S is unique here, and SDP on the projected goal agrees
    sdp = theory.solve(state, goal, mode="closest", method="sdp")
    assert sdp.optimal_time == pytest.approx(solution.optimal_time, rel=1e-6)
    assert sdp.residual == pytest.approx(floor, rel=1e-9)


def test_parallel_thrusts_are_infeasible_with_reason():
    state, goal = problem(11)
    V = state.thrust.copy()
    V[1] = 2.0 * V[0]  # parallel
    parallel = SwarmState.create(state.positions, V)
    result = run(parallel, goal, OptimalPlan())
    assert result.status == "infeasible"
    assert "linearly dependent" in result.message and "2 independent thrust vectors" in result.message
    assert result.metrics["residual"] == pytest.approx(np.sqrt(2 * objective_floor(parallel, goal)[0]), rel=1e-9)
    closest = run(parallel, goal, OptimalPlan.of(mode="closest"))
    assert closest.metrics["solver_status"] == "optimal"
    assert closest.metrics["residual"] == pytest.approx(result.metrics["residual"], rel=1e-7)
    assert closest.metrics["segments"] <= 4


def test_identical_thrusts_never_meet():
    V = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    state = SwarmState.create([[0.0, 0, 0], [1.0, 0, 0]], V)
    result = run(state, Goal.meet_mean(2), OptimalPlan())
    assert result.status == "infeasible" and "controls 0" in result.message
    closest = run(state, Goal.meet_mean(2), OptimalPlan.of(mode="closest"))
    assert closest.steps == 0 and closest.metrics["optimal_time"] == 0.0
    with pytest.raises(ValueError, match="never meet"):
        theory.two_agent_meeting(*state.positions, *V)


def test_goals_equal_to_starts_are_an_empty_plan():
    state, _ = problem(12)
    result = run(state, Goal.points(state.positions), OptimalPlan())
    assert result.status == "converged" and result.steps == 0
    assert result.metrics["optimal_time"] == 0.0 and result.metrics["segments"] == 0
    assert result.metrics["plan_duration"] == 0.0 and "time_ratio" not in result.metrics


def test_bad_arguments_are_clear_errors():
    with pytest.raises(ValueError, match=r"mode\n.*'exact' or 'closest'"):
        OptimalPlan.of(mode="fastest")
    with pytest.raises(ValueError, match=r"solver\n.*'CLARABEL' or 'SCS'"):
        OptimalPlan.of(solver="MOSEK")
    planar = SwarmState.create(np.zeros((2, 2)), np.eye(2))
    with pytest.raises(ValueError, match="3D"):
        OptimalPlan().reset(planar, Goal.origin(2, dim=2), np.random.default_rng(0))
    state, _ = problem(0)
    with pytest.raises(ValueError, match="goal for 3 agents"):
        theory.solve(state, Goal.origin(4))


# --- solver trouble is data ----------------------------------------------------------------


def test_solver_failure_is_data_and_scs_is_the_fallback(monkeypatch):
    state, goal = problem(13, 2)
    real = cp.Problem.solve

    def clarabel_fails(self, *args, solver=None, **kwargs):
        if solver == "CLARABEL":
            raise cp.error.SolverError("simulated Clarabel failure")
        return real(self, *args, solver=solver, **kwargs)

    monkeypatch.setattr(cp.Problem, "solve", clarabel_fails)
    solution = theory.solve(state, goal)
    assert solution.status == "optimal" and solution.solver == "SCS"
    assert "simulated Clarabel failure" in solution.message and "fell back to SCS" in solution.message

    monkeypatch.setattr(cp.Problem, "solve", lambda self, *a, **k: 1 / 0)
    result = run(state, goal, OptimalPlan())
    assert result.status == "solver_error" and result.steps == 0
    assert "ZeroDivisionError" in result.message and result.metrics["solver_status"] == "solver_error"
    # the closed form needs no solver
    square, square_goal = problem(13)
    assert run(square, square_goal, OptimalPlan()).status == "converged"


def test_a_plan_that_misses_the_goal_is_rejected(monkeypatch):
    state, goal = problem(14, 2)
    monkeypatch.setattr(planner, "refine", lambda plan, G, target: theory.SegmentPlan(plan.rotations,
                                                                               plan.durations * 1.001))
    result = run(state, goal, OptimalPlan())
    assert result.status == "solver_error" and result.steps == 0
    assert "plan rejected" in result.message
