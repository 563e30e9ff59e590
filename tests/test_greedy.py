"""The exact greedy controller (paper §III-F, docs/greedy.md) and full greedy runs."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import run_controller
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from swarmctl.control import Greedy, best_rotation
from swarmctl.core import rotations
from swarmctl.core.goals import Goal
from swarmctl.core.swarm import SwarmState
from swarmctl.sim.loop import simulate
from swarmctl.sim.stop import StopRule

SETTINGS = settings(max_examples=20, deadline=None, derandomize=True, database=None)
seeds = st.integers(min_value=0, max_value=2**32 - 1)


def unit_rows(rng, n, dim=3):
    v = rng.normal(size=(n, dim))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def rate(R, r, v):
    """sum_i r_i . R v_i."""
    return float(np.sum(r * (v @ R.T)))


def candidate_rotations():
    """20000 Haar-random rotations and a 40^3 grid of XYX Euler angles Rx(a) Ry(b) Rx(c)."""
    haar = Rotation.random(20000, rng=np.random.default_rng(123)).as_matrix()
    grid = np.linspace(-np.pi, np.pi, 40, endpoint=False)
    a, b, c = (g.ravel() for g in np.meshgrid(grid, grid, grid, indexing="ij"))
    euler = Rotation.from_euler("XYX", np.column_stack([a, b, c])).as_matrix()
    # Rotation.from_euler with upper-case (intrinsic) "XYX" is Rx(a) Ry(b) Rx(c):
    np.testing.assert_allclose(euler[1234], rotations.rx(a[1234]) @ rotations.ry(b[1234]) @ rotations.rx(c[1234]),
                               atol=1e-14)
    return np.concatenate([haar, euler])


CANDIDATES = candidate_rotations()


def problems():
    """(r, v) pairs: random, few agents, rank-deficient, det(M) < 0, and scaled."""
    rng = np.random.default_rng(99)
    out = []
    for n in (1, 2, 3, 4, 7):
        out.append((rng.normal(size=(n, 3)) * 3, unit_rows(rng, n) * rng.uniform(0.5, 2, size=(n, 1))))
    v = unit_rows(rng, 3)
    out.append((v @ np.diag([1.0, 1.0, -1.0]) @ rotations.haar(rng).T, v))  # M = sum r_i v_i^T with det < 0
    v = rng.uniform(0, 1, size=(5, 3))
    out.append((rng.normal(size=(5, 3)), v / np.linalg.norm(v, axis=1, keepdims=True)))  # reference-code octant
    return out


@pytest.mark.parametrize("problem", range(len(problems())))
def test_best_rotation_beats_brute_force_3d(problem):
    r, v = problems()[problem]
    R = best_rotation(r, v)
    assert R.shape == (3, 3)
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-12
    assert abs(np.linalg.det(R) - 1.0) < 1e-12
    M = r.T @ v
    brute = np.einsum("kij,ij->k", CANDIDATES, M).max()  # tr(R^T M) = sum_i r_i . R v_i
    best = rate(R, r, v)
    assert best >= brute - 1e-9
    # Analytic optimum of Wahba's problem: s1 + s2 + sign(det M) s3.
    s = np.linalg.svd(M, compute_uv=False)
    assert best == pytest.approx(s[0] + s[1] + np.sign(np.linalg.det(M)) * s[2], rel=1e-12, abs=1e-12)


@SETTINGS
@given(seed=seeds, n=st.integers(min_value=1, max_value=6))
def test_best_rotation_planar_beats_dense_angle_grid(seed, n):
    rng = np.random.default_rng(seed)
    r = rng.normal(size=(n, 2)) * 3
    v = unit_rows(rng, n, 2)
    R = best_rotation(r, v)
    assert R.shape == (2, 2)
    assert rotations.is_rotation(R, atol=1e-12)
    angles = np.linspace(-np.pi, np.pi, 100001)
    M = r.T @ v
    grid = np.cos(angles) * (M[0, 0] + M[1, 1]) + np.sin(angles) * (M[1, 0] - M[0, 1])
    best = rate(R, r, v)
    assert best >= grid.max() - 1e-9
    assert best == pytest.approx(np.hypot(M[0, 0] + M[1, 1], M[1, 0] - M[0, 1]), rel=1e-12, abs=1e-12)


@SETTINGS
@given(seed=seeds, n=st.integers(min_value=3, max_value=10))
def test_best_rotation_agrees_with_scipy_align_vectors(seed, n):
    rng = np.random.default_rng(seed)
    r = rng.normal(size=(n, 3)) * 2
    v = unit_rows(rng, n) * rng.uniform(0.5, 2, size=(n, 1))
    R = best_rotation(r, v)
    reference, _ = Rotation.align_vectors(r, v)  # lengths act as weights
    assert rate(R, r, v) == pytest.approx(rate(reference.as_matrix(), r, v), abs=1e-9)
    s = np.linalg.svd(r.T @ v, compute_uv=False)
    if s[1] - s[2] > 1e-6 * s[0] and s[2] > 1e-6 * s[0]:  # unique optimum: the rotations agree too
        np.testing.assert_allclose(R, reference.as_matrix(), atol=1e-7)


# --- full greedy runs -----------------------------------------------------------


def run(seed, n, goal_kind, stop, dim=3):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, dim)) * 5
    v = unit_rows(rng, n, dim)
    if goal_kind == "points":
        goal = Goal.points(rng.normal(size=(n, dim)) * 2)
    elif goal_kind == "mean":
        goal = Goal.meet_mean(n, dim)
    else:
        raise AssertionError(goal_kind)
    state = SwarmState.create(x, v)
    return state, goal, run_controller(state, goal, Greedy(), stop, rng=rng)  # the rng goes on from the problem


def check_run_invariants(state, goal, result):
    scale = max(1.0, result.initial_objective)
    assert np.all(np.diff(result.objective) <= 1e-12 * scale), "the objective increased"
    # Every recorded orientation is a rotation.
    R = result.orientation
    identity = np.eye(result.dim)
    assert np.abs(np.einsum("kji,kjl->kil", R, R) - identity).max() <= 1e-12
    assert np.abs(np.linalg.det(R) - 1.0).max() <= 1e-12
    # Kinematics of the record: x_{k+1} = x_k + tau_k R_{k+1} v (eq. 32), time = cumulative durations.
    steps = np.diff(result.positions, axis=0)
    np.testing.assert_allclose(steps, result.duration[1:, None, None] * result.world_thrust[1:], atol=1e-9)
    np.testing.assert_allclose(result.world_thrust, np.einsum("kij,nj->kni", R, state.thrust), atol=1e-12)
    np.testing.assert_allclose(result.time, np.cumsum(result.duration), rtol=1e-12, atol=1e-12)
    assert np.all(result.duration >= 0)
    np.testing.assert_allclose(result.objective, [goal.objective(p) for p in result.positions], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_three_agents_reach_arbitrary_goals(seed):
    state, goal, result = run(seed, 3, "points", StopRule(tol=1e-8, max_steps=10000))
    assert result.status == "converged", result.message
    assert result.final_objective <= 1e-8
    check_run_invariants(state, goal, result)


@pytest.mark.parametrize("seed", [0, 1])
def test_planar_greedy_run_is_monotone(seed):
    state, goal, result = run(seed, 3, "points", StopRule(tol=1e-8, max_steps=500), dim=2)
    check_run_invariants(state, goal, result)
    assert result.final_objective < result.initial_objective


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_four_agents_meet_at_their_mean(seed):
    state, goal, result = run(seed, 4, "mean", StopRule(tol=1e-8, max_steps=10000))
    assert result.status == "converged", result.message
    assert result.final_objective <= 1e-8 * result.initial_objective
    check_run_invariants(state, goal, result)
    # The meeting point is the unique solution p of x_i + S v_i = p (eq. 22-26): 12 equations, 12 unknowns.
    x, v = state.positions, state.thrust
    A = np.zeros((12, 12))
    for i in range(4):
        A[3 * i:3 * i + 3, :9] = np.kron(np.eye(3), v[i])  # S v_i with S stored row-major
        A[3 * i:3 * i + 3, 9:] = -np.eye(3)
    solution = np.linalg.solve(A, -x.reshape(-1))
    np.testing.assert_allclose(result.positions[-1].mean(axis=0), solution[9:], atol=1e-3)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_four_agents_with_arbitrary_goals_stall_at_least_squares_residual(seed):
    state, goal, result = run(seed, 4, "points", StopRule(tol=1e-8, max_steps=10000, stall_steps=200,
                                                          stall_rtol=1e-12))
    assert result.status == "stalled", result.message
    check_run_invariants(state, goal, result)
    # Final positions are x_i + S v_i for some 3x3 S: the best any control can do is the
    # least-squares residual of the goal error against {S v_i} (docs/reachability.md), and the greedy
    # stops only where sum_i r_i v_i^T = 0, i.e. exactly there.
    error = goal.d.reshape(4, 3) - state.positions
    St, *_ = np.linalg.lstsq(state.thrust, error, rcond=None)
    floor = 0.5 * np.sum((error - state.thrust @ St) ** 2)
    assert floor > 1.0
    assert result.final_objective >= floor * (1 - 1e-12)
    assert result.final_objective == pytest.approx(floor, rel=1e-6)


def test_identical_thrust_meet_mean_does_not_blow_up():
    # With identical thrust vectors every rotation moves all agents alike: C w = 0 up to
    # round-off, V cannot change, and the step must be 0, not (round-off)/(round-off).
    rng = np.random.default_rng(1)
    x = rng.normal(size=(3, 3))
    v = np.tile(unit_rows(rng, 1), (3, 1))
    state = SwarmState.create(x, v)
    goal = Goal.meet_mean(3)
    result = simulate(state, goal, Greedy(), StopRule(max_steps=20, stall_steps=5), rng)
    assert np.abs(result.positions).max() < 100.0
    assert result.duration.max() < 100.0
    assert np.all(np.diff(result.objective) <= 1e-12 * result.initial_objective)


def test_greedy_step_uses_the_best_rotation_and_eq31():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(3, 3)) * 5
    v = unit_rows(rng, 3)
    state = SwarmState.create(x, v, rotations.haar(rng))
    goal = Goal.points(rng.normal(size=(3, 3)))
    controller = Greedy()
    controller.reset(state, goal, rng)
    commands = controller(state, goal)
    from swarmctl.core.commands import apply

    after = apply(state, commands)
    target = best_rotation(goal.residual(x), v)
    np.testing.assert_allclose(after.orientation, target, atol=1e-13)
    e = goal.d.reshape(3, 3) - x
    w = v @ target.T
    tau = max(0.0, np.sum(e * w) / np.sum(w * w))  # eq. (31)
    assert after.time - state.time == pytest.approx(tau, rel=1e-12)
    np.testing.assert_allclose(after.positions, x + tau * w, atol=1e-12)


def test_same_seed_gives_identical_runs():
    stop = StopRule(tol=1e-8, max_steps=300)
    _, _, first = run(7, 4, "points", stop)
    _, _, second = run(7, 4, "points", stop)
    assert first.status == second.status and first.message == second.message
    for name in ("time", "objective", "duration", "orientation", "positions", "world_thrust", "markers"):
        assert np.array_equal(getattr(first, name), getattr(second, name)), name
    _, _, other = run(8, 4, "points", stop)
    assert not np.array_equal(first.positions[0], other.positions[0])
