"""Rank of R_v, four-agent meeting point, planar meeting points (paper §II, §III-C)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import EXPERIMENTS, invoke

from swarmctl import theory
from swarmctl.control import Greedy
from swarmctl.core import rotations, sampling
from swarmctl.core.goals import Goal
from swarmctl.core.swarm import SwarmState
from swarmctl.sim.loop import simulate
from swarmctl.sim.stop import StopRule
from swarmctl.theory.assessment import analyze, verdict
from swarmctl.theory.meeting import SingularMeetingError

# --- rank of R_v ------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("seed", range(3))
def test_controllable_dof_equals_rank_of_rv(n, seed):
    rng = np.random.default_rng(seed)
    thrust = sampling.sphere(rng, n, 3)
    expected = min(3 * n, 9)
    assert theory.controllable_dof(thrust) == expected
    assert theory.rv_rank(thrust, rng=rng) == expected
    # Explicit rotations (the paper's XYX chain) give the same rank once there are >= 9.
    chain = np.stack([rotations.rx(a) @ rotations.ry(b) @ rotations.rx(c)
                      for a, b, c in rng.uniform(0, 2 * np.pi, (20, 3))])
    assert theory.rv_rank(thrust, chain) == expected


@pytest.mark.parametrize("n", [3, 5])
def test_dependent_thrusts_give_six_dof(n):
    rng = np.random.default_rng(4)
    basis = sampling.sphere(rng, 2, 3)
    thrust = rng.normal(size=(n, 2)) @ basis  # all in one plane: rank 2
    assert theory.controllable_dof(thrust) == 6
    assert theory.rv_rank(thrust, rng=rng) == 6
    identical = np.repeat(basis[:1], n, axis=0)  # rank 1
    assert theory.controllable_dof(identical) == theory.rv_rank(identical) == 3


def test_few_rotations_limit_the_rank():
    thrust = sampling.sphere(np.random.default_rng(5), 4, 3)
    some = rotations.haar(np.random.default_rng(6), 4)
    assert theory.rv_rank(thrust, some) == 4


def test_planar_rank_is_two():
    thrust = sampling.sphere(np.random.default_rng(7), 5, 2)
    assert theory.controllable_dof(thrust) == theory.rv_rank(thrust) == 2


def test_rank_shape_errors():
    with pytest.raises(ValueError, match="thrust"):
        theory.rv_rank(np.ones((3, 4)))
    with pytest.raises(ValueError, match="rotations"):
        theory.rv_rank(np.ones((3, 3)), np.eye(3))


# --- four agents in space ------------------------------------------------------------


@pytest.mark.parametrize("seed", [1, 3, 4])
def test_four_agent_meeting_point_is_where_greedy_meets(seed):
    rng = np.random.default_rng(seed)
    x, v = sampling.normal(rng, 4, 3, 5.0), sampling.sphere(rng, 4, 3)
    assert np.linalg.cond(theory.meeting_matrix(v)) < 15  # well-conditioned seed
    point = theory.four_agent_meeting_point(x, v)
    result = simulate(SwarmState.create(x, v), Goal.meet_mean(4), Greedy.of(solver="exact"),
                      StopRule(tol=1e-12, max_steps=50_000), np.random.default_rng(0))
    assert result.status == "converged"
    end = result.positions[-1]
    assert np.linalg.norm(end - point, axis=1).max() <= 1e-4 * max(1.0, np.linalg.norm(point))


@pytest.mark.parametrize("seed", range(10))
def test_meeting_point_solves_eq23_in_any_orientation(seed):
    rng = np.random.default_rng(50 + seed)
    x, v = sampling.normal(rng, 4, 3, 5.0), sampling.sphere(rng, 4, 3) * rng.uniform(0.5, 2, (4, 1))
    S = theory.four_agent_integrated_rotation(x, v)
    for i in range(3):  # eq. (23): x_i - x_{i+1} = S (v_{i+1} - v_i)
        np.testing.assert_allclose(x[i] - x[i + 1], S @ (v[i + 1] - v[i]), atol=1e-10)
    point = theory.four_agent_meeting_point(x, v)
    np.testing.assert_allclose(x + v @ S.T, np.broadcast_to(point, (4, 3)), atol=1e-10)
    # The point does not depend on the current orientation (S ranges over all 3x3).
    R = rotations.haar(rng)
    np.testing.assert_allclose(theory.four_agent_meeting_point(x, v @ R.T), point, atol=1e-9)


def test_meeting_matrix_matches_eq25_row_major():
    v = sampling.sphere(np.random.default_rng(8), 4, 3)
    A = theory.meeting_matrix(v)
    R_t = np.random.default_rng(9).normal(size=(3, 3))
    expected = np.concatenate([R_t @ (v[k + 1] - v[k]) for k in range(3)])
    np.testing.assert_allclose(A @ R_t.reshape(-1), expected, atol=1e-14)
    d = v[1] - v[0]
    np.testing.assert_array_equal(A[:3], np.kron(np.eye(3), d[None, :]))  # eq. (25): blocks on the diagonal
    np.testing.assert_array_equal(A[0], np.concatenate([d, np.zeros(6)]))


@pytest.mark.parametrize("thrust, rank", [
    (np.array([[1.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]), 6),  # two identical thrusts
    (np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0]]), 6),  # coplanar differences
    (np.array([[0, 0, 1.0]] * 4), 0),
])
def test_singular_meeting_matrix_raises(thrust, rank):
    x = sampling.normal(np.random.default_rng(10), 4, 3)
    with pytest.raises(SingularMeetingError, match=rf"singular \(rank {rank}\)"):
        theory.four_agent_meeting_point(x, thrust)
    assert issubclass(SingularMeetingError, ValueError)


def test_four_agent_shape_errors():
    with pytest.raises(ValueError, match=r"4 agents"):
        theory.four_agent_meeting_point(np.zeros((3, 3)), np.eye(3))
    with pytest.raises(ValueError, match=r"\(n_agents, 3\)"):
        theory.four_agent_meeting_point(np.zeros((4, 2)), np.ones((4, 2)))


# --- two agents in the plane ----------------------------------------------------------


def random_pair(rng, speeds=(1.0, 1.0)):
    x1, x2 = rng.normal(size=(2, 2)) * 5
    v1, v2 = sampling.sphere(rng, 2, 2) * np.array(speeds)[:, None]
    return x1, x2, v1, v2


@pytest.mark.parametrize("seed", range(25))
def test_corrected_eq3_equals_direct_solve(seed):
    rng = np.random.default_rng(300 + seed)
    speed = rng.uniform(0.3, 3.0)
    x1, x2, v1, v2 = random_pair(rng, (speed, speed))
    phi1, phi2 = np.arctan2(v1[1], v1[0]), np.arctan2(v2[1], v2[0])
    point = theory.planar_meeting_point(x1, x2, phi1, phi2)
    direct, theta, t = theory.planar_fastest_meeting(x1, x2, v1, v2)
    R = rotations.rot2(theta)
    np.testing.assert_allclose(x1 + t * R @ v1, x2 + t * R @ v2, atol=1e-10)  # the direct solve meets
    np.testing.assert_allclose(point, direct, atol=1e-9)
    np.testing.assert_allclose(theory.planar_meeting_point_from_thrust(x1, x2, v1, v2), direct, atol=1e-9)
    # Heading offsets by 2 pi do not matter.
    np.testing.assert_allclose(theory.planar_meeting_point(x1, x2, phi1 + 2 * np.pi, phi2), direct, atol=1e-9)


def test_eq3_assumes_equal_speeds():
    rng = np.random.default_rng(400)
    x1, x2, v1, v2 = random_pair(rng, (1.0, 2.0))
    direct, _, _ = theory.planar_fastest_meeting(x1, x2, v1, v2)
    eq3 = theory.planar_meeting_point(x1, x2, np.arctan2(v1[1], v1[0]), np.arctan2(v2[1], v2[0]))
    assert np.linalg.norm(eq3 - direct) > 0.1
    np.testing.assert_allclose(theory.planar_meeting_point_from_thrust(x1, x2, v1, v2), direct, atol=1e-9)
    # Same heading, different speeds: still a unique meeting point.
    point = theory.planar_meeting_point_from_thrust(x1, x2, v1, 2 * v1)
    np.testing.assert_allclose(point, theory.planar_fastest_meeting(x1, x2, v1, 2 * v1)[0], atol=1e-9)


def test_antiparallel_equal_speeds_meet_at_the_midpoint():
    x1, x2 = np.array([0.0, 0.0]), np.array([3.0, 4.0])
    point = theory.planar_meeting_point_from_thrust(x1, x2, np.array([0.0, 1.0]), np.array([0.0, -1.0]))
    np.testing.assert_allclose(point, [1.5, 2.0], atol=1e-15)


def test_parallel_headings_raise():
    x1, x2 = np.array([0.0, 0.0]), np.array([1.0, 2.0])
    with pytest.raises(ValueError, match="parallel"):
        theory.planar_meeting_point(x1, x2, 0.3, 0.3)
    with pytest.raises(ValueError, match="parallel"):
        theory.planar_meeting_point(x1, x2, 0.3, 0.3 + 2 * np.pi)
    with pytest.raises(ValueError, match="parallel"):
        theory.planar_meeting_point_from_thrust(x1, x2, [0.6, 0.8], [0.6, 0.8])
    with pytest.raises(ValueError, match="never meet"):
        theory.fastest_meeting_time(x1, x2, [0.6, 0.8], [0.6, 0.8])


def test_pairwise_meeting_points_are_reached_by_one_rotation():
    rng = np.random.default_rng(500)
    n = 5
    x = sampling.normal(rng, n, 2, 5.0)
    v = sampling.sphere(rng, n, 2)
    R0 = rotations.rot2(0.7)
    state = SwarmState.create(x, v, R0)
    pairs = theory.pairwise_meeting_points(x, state.world_thrust())
    assert len(pairs) == n * (n - 1) // 2
    assert [(i, j) for i, j, _, _ in pairs] == [(i, j) for i in range(n) for j in range(i + 1, n)]
    w = state.world_thrust()
    for i, j, point, t in pairs:
        np.testing.assert_allclose(t, np.linalg.norm(x[i] - x[j]) / np.linalg.norm(w[i] - w[j]), rtol=1e-14)
        # The single rotation that turns w_i towards the point; then both are there at time t.
        gap = point - x[i]
        theta = np.arctan2(gap[1], gap[0]) - np.arctan2(w[i, 1], w[i, 0])
        end = state.rotate(rotations.rot2(theta)).translate(t)
        np.testing.assert_allclose(end.positions[i], point, atol=1e-10)
        np.testing.assert_allclose(end.positions[j], point, atol=1e-10)
        others = [k for k in range(n) if k not in (i, j)]
        assert np.linalg.norm(end.positions[others] - point, axis=1).min() > 1e-6  # generic: no triple meeting


def test_pairwise_skips_identical_thrusts():
    x = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    v = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    pairs = theory.pairwise_meeting_points(x, v)
    assert [(i, j) for i, j, _, _ in pairs] == [(0, 2), (1, 2)]


def test_fastest_meeting_time_in_3d_is_achieved():
    rng = np.random.default_rng(600)
    x1, x2 = rng.normal(size=(2, 3)) * 5
    v1, v2 = sampling.sphere(rng, 2, 3)
    t = theory.fastest_meeting_time(x1, x2, v1, v2)
    # One rotation aligning R (v1 - v2) with x2 - x1 (eq. 5-6 style), then translate for t.
    from swarmctl.core.rotations import aligning_rotation
    R = aligning_rotation(v1 - v2, x2 - x1)
    np.testing.assert_allclose(x1 + t * R @ v1, x2 + t * R @ v2, atol=1e-10)
    assert theory.fastest_meeting_time(x1, x1, v1, v2) == 0.0


def test_planar_shape_errors():
    with pytest.raises(ValueError, match="x1"):
        theory.planar_meeting_point(np.zeros(3), np.zeros(2), 0.0, 1.0)
    with pytest.raises(ValueError, match="one shape"):
        theory.fastest_meeting_time(np.zeros(2), np.zeros(3), np.ones(2), np.ones(3))
    with pytest.raises(ValueError, match=r"\(n_agents, 2\)"):
        theory.pairwise_meeting_points(np.zeros((3, 3)), np.ones((3, 3)))


def test_an_infinite_objective_is_not_called_reachable():
    """inf <= 1e-12 * inf held, so a goal at an infinite distance was 'reachable' (issue 20)."""
    far = SwarmState.create(np.array([[1e300, 0, 0], [0, 1, 0], [0, 0, 1.0]]), np.eye(3))
    with np.errstate(over="ignore"):
        report = analyze(far, Goal.origin(3, 3))
    assert report["objective"] == np.inf and report["reachable"] is False
    near = SwarmState.create(np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1.0]]), np.eye(3))
    assert analyze(near, Goal.origin(3, 3))["reachable"] is True


# --- what analyze's verdict assumes ----------------------------------------------


def _blocks(stdout: str) -> dict[str, str]:
    """``swarmctl analyze``'s text, one block per variant (a line ``name: n agents in 3D`` starts each)."""
    blocks: dict[str, list[str]] = {}
    for line in stdout.splitlines():
        if not line.startswith(" "):
            blocks[line.split(":")[0]] = []
        blocks[next(reversed(blocks))].append(line)
    return {name: "\n".join(lines) for name, lines in blocks.items()}


def test_analyze_says_its_verdict_assumes_no_noise():
    """Issue 22: the perturbed variant of experiments/perturbation.yaml was called "not reachable by any
    command sequence", and every run of it converges: the floor is the noise-free model's, and thrust
    perturbations change the body thrusts every step."""
    result = invoke("analyze", EXPERIMENTS / "perturbation.yaml")
    assert result.exit_code == 0, result.output
    blocks = _blocks(result.stdout)
    assert set(blocks) == {"unperturbed", "perturbed"}
    assert "(not reachable by any command sequence)" in blocks["unperturbed"] and "noise" not in blocks["unperturbed"]
    perturbed = blocks["perturbed"]
    assert "any command sequence" not in perturbed
    assert "(not reachable by exact commands without noise)" in perturbed
    assert "assumes no noise" in perturbed and "noise.thrust_sigma = 0.1" in perturbed
    assert "may converge even so" in perturbed
    assert len(perturbed.splitlines()) == 4  # the heading, the ranks, the verdict and one line about the noise


def test_verdict_of_a_noisy_run_is_marked_as_the_noise_free_models():
    state = SwarmState.create(np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]]), np.eye(4, 3) + 0.1)
    goal = Goal.origin(4, 3)
    exact = analyze(state, goal)
    assert "noise" not in exact and not exact["reachable"]  # four agents to one point: 12 equations, 9 DOF
    assert verdict(exact) == [f"objective {exact['objective']:.6g}; least reachable objective "
                              f"{exact['objective_floor']:.6g} (not reachable by any command sequence)"]
    perturbed = analyze(state, goal, thrust_sigma=0.1)
    assert perturbed["noise"] == {"thrust_sigma": 0.1}
    assert {k: v for k, v in perturbed.items() if k != "noise"} == exact  # the same noise-free analysis
    lines = verdict(perturbed)
    assert len(lines) == 2 and "without noise" in lines[0] and "any command sequence" not in lines[0]
    assert "thrust_sigma = 0.1" in lines[1] and "may converge" in lines[1]
    reachable = analyze(SwarmState.create(np.eye(3), np.eye(3)), Goal.origin(3, 3), position_sigma=0.02)
    lines = verdict(reachable)
    assert reachable["reachable"] and lines[0].endswith("(reachable without noise)")
    assert "position_sigma = 0.02" in lines[1] and "no promise" in lines[1]
