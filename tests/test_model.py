"""Exact kinematics of the swarm model (docs/model.md, paper §III-B, eq. 7 and 8)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad_vec
from scipy.spatial.transform import Rotation

from swarmctl.core import rotations
from swarmctl.core.swarm import SwarmState

PI = np.pi
SETTINGS = settings(max_examples=30, deadline=None, derandomize=True, database=None)
seeds = st.integers(min_value=0, max_value=2**32 - 1)
rates = st.sampled_from([0.25, 0.5, 1.0, 2.0, 8.0])
X, Y = np.eye(3)[0], np.eye(3)[1]

# Eq. (7), applied left to right as successive revolutions: (axis, signed angle).
EQ7 = [(X, PI), (Y, -PI), (X, -PI), (Y, PI), (X, -PI), (Y, PI), (X, PI), (Y, -PI)]


def random_thrust(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True) * rng.uniform(0.5, 2.0, size=(n, 1))


def helix(theta, v):
    """The paper's §III-B displacement for revolving ``theta`` about local x at rate 1 from R = I."""
    vx, vy, vz = v
    return np.array([
        theta * vx,
        vz * (np.cos(theta) - 1.0) + vy * np.sin(theta),
        vy * (1.0 - np.cos(theta)) + vz * np.sin(theta),
    ])


def eq8_waypoints(v):
    """Eq. (8) as printed (times 1/w), for an agent starting at the origin."""
    vx, vy, vz = v
    return np.array([
        [PI * vx, -2 * vz, 2 * vy],
        [PI * vx + 2 * vz, -PI * vy - 2 * vz, 2 * vx + 2 * vy],
        [2 * vz, -PI * vy, 2 * vx + 4 * vy],
        [0.0, 0.0, 4 * vx + 4 * vy],
        [PI * vx, 2 * vz, 4 * vx + 2 * vy],
        [PI * vx - 2 * vz, -PI * vy + 2 * vz, 2 * vx + 2 * vy],
        [-2 * vz, -PI * vy, 2 * vx],
        [0.0, 0.0, 0.0],
    ])


def run_sequence(state, sequence, rate, frame, pieces=1):
    """Apply the revolutions, each split into ``pieces`` equal sub-revolutions; return
    the states after every sub-revolution (the first is ``state``)."""
    states = [state]
    for axis, angle in sequence:
        for _ in range(pieces):
            states.append(states[-1].revolve(axis, rate, angle / pieces, frame))
    return states


# --- translate ------------------------------------------------------------------


@SETTINGS
@given(seed=seeds, tau=st.floats(min_value=0.0, max_value=50.0))
def test_translate_moves_along_held_rotation(seed, tau):
    rng = np.random.default_rng(seed)
    R = rotations.haar(rng)
    x0 = rng.normal(size=(5, 3)) * 5
    v = random_thrust(rng, 5)
    state = SwarmState.create(x0, v, R, time=1.5)
    moved = state.translate(tau)
    expected = x0 + tau * np.array([R @ vi for vi in v])
    np.testing.assert_allclose(moved.positions, expected, rtol=0, atol=1e-12 * (1 + tau))
    assert moved.time == pytest.approx(1.5 + tau, abs=1e-15)
    np.testing.assert_array_equal(moved.orientation, R)
    np.testing.assert_array_equal(moved.thrust, v)
    np.testing.assert_array_equal(state.positions, x0)  # the old state is untouched


@pytest.mark.parametrize("tau", [-1e-9, -1.0, float("nan")])
def test_translate_rejects_negative_duration(tau):
    state = SwarmState.create(np.zeros((2, 3)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="duration"):
        state.translate(tau)


# --- the helix of §III-B --------------------------------------------------------


@pytest.mark.parametrize("frame", ["body", "world"])
@pytest.mark.parametrize("theta", [0.3, 1.0, PI / 2, PI, 2.5, 4.0, 2 * PI, 9.0, -0.3, -PI / 2, -PI, -4.0, -2 * PI])
def test_helix_formula_about_local_x(theta, frame):
    # A negative angle in model.revolve means turning the other way for the (positive)
    # time |theta|/w: the displacement is int_0^|theta| Rx(-u) v du = sign(theta) * helix(theta).
    rng = np.random.default_rng(7)
    v = random_thrust(rng, 6)
    x0 = rng.normal(size=(6, 3))
    state = SwarmState.create(x0, v).revolve(X, 1.0, theta, frame)
    expected = np.array([np.sign(theta) * helix(theta, vi) for vi in v])
    np.testing.assert_allclose(state.positions - x0, expected, atol=1e-12)
    np.testing.assert_allclose(state.orientation, rotations.rx(theta), atol=1e-13)
    assert state.time == pytest.approx(abs(theta), rel=1e-15)


@SETTINGS
@given(seed=seeds, direction=st.sampled_from([1.0, -1.0]), frame=st.sampled_from(["body", "world"]))
def test_full_revolution_about_x_displaces_by_2pi_vx(seed, direction, frame):
    rng = np.random.default_rng(seed)
    v = random_thrust(rng, 7)
    x0 = rng.normal(size=(7, 3)) * 5
    state = SwarmState.create(x0, v).revolve(X, 1.0, direction * 2 * PI, frame)
    expected = np.zeros_like(v)
    expected[:, 0] = 2 * PI * v[:, 0]
    np.testing.assert_allclose(state.positions - x0, expected, atol=1e-12)
    np.testing.assert_allclose(state.orientation, np.eye(3), atol=1e-13)


@SETTINGS
@given(seed=seeds, theta=st.floats(min_value=-10.0, max_value=10.0), rate=rates,
       frame=st.sampled_from(["body", "world"]))
def test_revolution_scales_with_inverse_rate(seed, theta, rate, frame):
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    R0 = rotations.haar(rng)
    x0 = rng.normal(size=(4, 3))
    state = SwarmState.create(x0, random_thrust(rng, 4), R0)
    unit = state.revolve(axis, 1.0, theta, frame)
    fast = state.revolve(axis, rate, theta, frame)
    np.testing.assert_allclose(fast.positions - x0, (unit.positions - x0) / rate, atol=1e-12)
    np.testing.assert_allclose(fast.orientation, unit.orientation, atol=1e-14)
    assert fast.time == pytest.approx(abs(theta) / rate, rel=1e-14, abs=1e-300)


@SETTINGS
@given(seed=seeds, theta=st.floats(min_value=-7.0, max_value=7.0), frame=st.sampled_from(["body", "world"]))
def test_revolution_is_additive_in_angle(seed, theta, frame):
    # Splitting a revolution into pieces traverses the same exact path.
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    state = SwarmState.create(rng.normal(size=(3, 3)), random_thrust(rng, 3), rotations.haar(rng))
    once = state.revolve(axis, 1.7, theta, frame)
    pieces = run_sequence(state, [(axis, theta)], 1.7, frame, pieces=7)[-1]
    np.testing.assert_allclose(pieces.positions, once.positions, atol=1e-11)
    np.testing.assert_allclose(pieces.orientation, once.orientation, atol=1e-12)
    assert pieces.time == pytest.approx(once.time, rel=1e-12, abs=1e-300)


@pytest.mark.parametrize("frame", ["body", "world"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_closed_form_matches_numerical_integration(seed, frame):
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    R0 = rotations.haar(rng)
    v = random_thrust(rng, 4)
    x0 = rng.normal(size=(4, 3))
    rate = rng.uniform(0.5, 3.0)
    for theta in (rng.uniform(0.5, 7.0), -rng.uniform(0.5, 7.0)):
        s, A = np.sign(theta), abs(theta)
        state = SwarmState.create(x0, v, R0).revolve(axis, rate, theta, frame)

        def R_of(t, s=s):
            turn = Rotation.from_rotvec(axis * s * rate * t).as_matrix()
            return R0 @ turn if frame == "body" else turn @ R0

        # dx/dt = R(t) v, integrated adaptively with scipy.
        integral, _ = quad_vec(lambda t: (v @ R_of(t).T).ravel(), 0.0, A / rate, epsabs=1e-13, epsrel=1e-13)
        np.testing.assert_allclose(state.positions - x0, integral.reshape(4, 3), atol=1e-10)
        np.testing.assert_allclose(state.orientation, R_of(A / rate), atol=1e-12)
        assert state.time == pytest.approx(A / rate, rel=1e-14)

        # Many tiny instantaneous rotations and straight translations (midpoint rule, O(h^2)).
        steps = 1000
        half = rotations.axis_angle(axis, theta / steps / 2)
        stepped = SwarmState.create(x0, v, R0)
        for _ in range(steps):
            stepped = stepped.rotate(half, frame).translate(A / rate / steps).rotate(half, frame)
        np.testing.assert_allclose(stepped.positions, state.positions, atol=1e-5)
        np.testing.assert_allclose(stepped.orientation, state.orientation, atol=1e-11)
        assert stepped.time == pytest.approx(state.time, rel=1e-12)


# --- station keeping: eq. (7) and (8) ------------------------------------------


def test_eq7_rotations_multiply_to_identity():
    product = np.eye(3)
    for axis, angle in EQ7:
        product = product @ rotations.axis_angle(axis, angle)
    np.testing.assert_allclose(product, np.eye(3), atol=1e-14)


@SETTINGS
@given(seed=seeds, rate=rates, frame=st.sampled_from(["body", "world"]), identity_start=st.booleans())
def test_eq7_returns_every_agent_to_its_start(seed, rate, frame, identity_start):
    rng = np.random.default_rng(seed)
    x0 = rng.normal(size=(7, 3)) * 5
    R0 = np.eye(3) if identity_start else rotations.haar(rng)
    state = SwarmState.create(x0, random_thrust(rng, 7), R0)
    final = run_sequence(state, EQ7, rate, frame)[-1]
    np.testing.assert_allclose(final.positions, x0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(final.orientation, R0, rtol=0, atol=1e-12)
    assert final.time == pytest.approx(8 * PI / rate, rel=1e-14)


@SETTINGS
@given(seed=seeds, rate=rates)
def test_eq8_waypoints_are_world_axis_waypoints(seed, rate):
    # docs/errata.md: the waypoints printed in eq. (8) are those of revolutions about the
    # fixed world axes, although the paper says "current local axes". All eight, as
    # extracted, agree with the world-axis composition (none is garbled).
    rng = np.random.default_rng(seed)
    v = random_thrust(rng, 1)
    state = SwarmState.create(np.zeros((1, 3)), v)
    states = run_sequence(state, EQ7, rate, "world")[1:]
    got = np.array([s.positions[0] for s in states])
    np.testing.assert_allclose(got, eq8_waypoints(v[0]) / rate, rtol=0, atol=1e-12)


@SETTINGS
@given(seed=seeds)
def test_eq7_in_body_axes_closes_through_other_waypoints(seed):
    rng = np.random.default_rng(seed)
    v = rng.uniform(0.3, 1.0, size=(1, 3)) * rng.choice([-1.0, 1.0], size=(1, 3))  # generic: no zero component
    states = run_sequence(SwarmState.create(np.zeros((1, 3)), v), EQ7, 1.0, "body")[1:]
    got = np.array([s.positions[0] for s in states])
    expected = eq8_waypoints(v[0])
    np.testing.assert_allclose(got[-1], 0.0, atol=1e-12)  # it still closes ...
    np.testing.assert_allclose(got[0], expected[0], atol=1e-12)  # the first revolution is common to both
    assert np.abs(got - expected).max(axis=1).max() > 0.1  # ... but not through eq. (8)'s waypoints
    # Waypoints 2-6 all differ (body composition is the world one with the order reversed).
    assert np.all(np.abs(got[1:6] - expected[1:6]).max(axis=1) > 1e-3)


@pytest.mark.parametrize("frame", ["body", "world"])
def test_eq7_deviation_scales_with_inverse_rate(frame):
    rng = np.random.default_rng(3)
    x0 = rng.normal(size=(7, 3))
    state = SwarmState.create(x0, random_thrust(rng, 7), rotations.haar(rng))
    scaled = []
    for rate in (0.5, 1.0, 2.0, 8.0):
        states = run_sequence(state, EQ7, rate, frame, pieces=64)
        path = np.stack([s.positions for s in states])  # (samples, n, 3)
        deviation = np.linalg.norm(path - x0, axis=2).max()
        scaled.append(deviation * rate)
        np.testing.assert_allclose(path[-1], x0, atol=1e-11)
    assert scaled[0] > 0.5  # a real excursion, not a trivially closed path
    np.testing.assert_allclose(scaled, scaled[0], rtol=1e-12)


# --- SO(3) over long runs -------------------------------------------------------


def test_orientation_stays_in_so3_over_a_million_compositions():
    rng = np.random.default_rng(11)
    pool = list(Rotation.from_rotvec(rng.normal(scale=0.2, size=(1000, 3))).as_matrix())
    # Follow the pool with its inverses in reverse, so that R returns to I every 2000
    # compositions: this checks that compose computes the product, not just some rotation.
    cycle = pool + [dR.T for dR in reversed(pool)]
    compose = rotations.compose
    R = np.eye(3)
    identity = np.eye(3)
    worst_orth, worst_det, worst_return = 0.0, 0.0, 0.0
    start = time.perf_counter()
    for _ in range(500):  # 500 * 2000 = 10**6 compositions
        for dR in pool:
            R = compose(R, dR, "body")
        worst_orth = max(worst_orth, np.abs(R.T @ R - identity).max())
        worst_det = max(worst_det, abs(np.linalg.det(R) - 1.0))
        for dR in cycle[1000:]:
            R = compose(R, dR, "body")
        worst_return = max(worst_return, np.abs(R - identity).max())
    elapsed = time.perf_counter() - start
    worst_orth = max(worst_orth, np.abs(R.T @ R - identity).max())
    worst_det = max(worst_det, abs(np.linalg.det(R) - 1.0))
    assert worst_orth < 1e-12
    assert worst_det < 1e-12
    assert worst_return < 1e-9
    print(f"10**6 compositions in {elapsed:.2f} s")


def test_state_rotate_stays_in_so3_in_world_frame():
    rng = np.random.default_rng(12)
    pool = Rotation.from_rotvec(rng.normal(scale=0.5, size=(500, 3))).as_matrix()
    state = SwarmState.create(np.zeros((2, 3)), np.ones((2, 3)))
    for k in range(20_000):
        state = state.rotate(pool[k % 500], "world")
    R = state.orientation
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-12
    assert abs(np.linalg.det(R) - 1.0) < 1e-12


# --- planar model ---------------------------------------------------------------


@pytest.mark.parametrize("direction", [1.0, -1.0])
@pytest.mark.parametrize("rate", [0.5, 1.0, 3.0])
def test_planar_revolution_is_a_circle_of_radius_v_over_w(rate, direction):
    rng = np.random.default_rng(5)
    x0 = rng.normal(size=(4, 2)) * 3
    v = rng.normal(size=(4, 2))
    angle0 = 0.7
    R0 = rotations.rot2(angle0)
    state = SwarmState.create(x0, v, R0)
    pieces = 360
    states = run_sequence(state, [(None, direction * 2 * PI)], rate, "body", pieces=pieces)
    path = np.stack([s.positions for s in states])  # (pieces + 1, n, 2)
    np.testing.assert_allclose(path[-1], x0, atol=1e-12)
    np.testing.assert_allclose(states[-1].orientation, R0, atol=1e-12)
    assert states[-1].time == pytest.approx(2 * PI / rate, rel=1e-12)
    radius = np.linalg.norm(v, axis=1) / rate
    # Centre: x0 + s R0 K v / w, with K the 2D generator (rotation by +90 degrees).
    K = np.array([[0.0, -1.0], [1.0, 0.0]])
    centre = x0 + direction * (v @ (R0 @ K).T) / rate
    np.testing.assert_allclose(path[:-1].mean(axis=0), centre, atol=1e-12)  # equally spaced samples
    distance = np.linalg.norm(path - centre, axis=2)
    np.testing.assert_allclose(distance.max(axis=0), radius, rtol=1e-12)
    np.testing.assert_allclose(distance, np.broadcast_to(radius, distance.shape), rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(path - x0, axis=2).max(axis=0), 2 * radius, rtol=1e-4)


# --- bad inputs -----------------------------------------------------------------


@pytest.mark.parametrize(
    "positions, thrust, name",
    [
        (np.zeros((3, 4)), np.ones((3, 4)), "positions"),
        (np.zeros(3), np.ones(3), "positions"),
        (np.zeros((2, 3, 1)), np.ones((2, 3, 1)), "positions"),
        (np.array([[0.0, np.nan, 0.0], [1.0, 1.0, 1.0]]), np.ones((2, 3)), "positions"),
        (np.array([[0.0, np.inf, 0.0], [1.0, 1.0, 1.0]]), np.ones((2, 3)), "positions"),
        (np.zeros((2, 3)), np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), "thrust"),
        (np.zeros((2, 3)), np.array([[1.0, np.nan, 0.0], [1.0, 0.0, 0.0]]), "thrust"),
        (np.zeros((2, 3)), np.ones((3, 3)), "thrust"),
        (np.zeros((2, 3)), np.ones((2, 2)), "thrust"),
    ],
)
def test_create_rejects_bad_arrays(positions, thrust, name):
    with pytest.raises(ValueError, match=name):
        SwarmState.create(positions, thrust)


@pytest.mark.parametrize("orientation", [2 * np.eye(3), np.diag([1.0, 1.0, -1.0]), np.eye(2)])
def test_create_rejects_bad_orientation(orientation):
    with pytest.raises(ValueError, match="orientation"):
        SwarmState.create(np.zeros((2, 3)), np.ones((2, 3)), orientation)


@pytest.mark.parametrize("rate", [0.0, -1.0, float("nan"), float("inf")])
def test_revolve_rejects_bad_rate(rate):
    state = SwarmState.create(np.zeros((2, 3)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="rate"):
        state.revolve(X, rate, 1.0)


@pytest.mark.parametrize("axis", [np.zeros(3), np.ones(2), np.array([np.nan, 0.0, 0.0])])
def test_revolve_rejects_bad_axis(axis):
    state = SwarmState.create(np.zeros((2, 3)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="axis"):
        state.revolve(axis, 1.0, 1.0)


@pytest.mark.parametrize("angle", [float("nan"), float("inf")])
def test_revolve_rejects_non_finite_angle(angle):
    state = SwarmState.create(np.zeros((2, 3)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="angle"):
        state.revolve(X, 1.0, angle)


def test_bad_frame_is_rejected():
    state = SwarmState.create(np.zeros((2, 3)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="frame"):
        state.rotate(np.eye(3), "local")
    with pytest.raises(ValueError, match="frame"):
        state.revolve(X, 1.0, 1.0, "local")


@pytest.mark.parametrize("dR", [2 * np.eye(3), np.diag([1.0, 1.0, -1.0]), np.ones((3, 3))])
def test_rotate_rejects_a_non_rotation(dR):
    # A non-rotation increment must not be silently turned into something else:
    # compose's single Newton step maps 2 I to -I (det -1), a reflection.
    state = SwarmState.create(np.zeros((2, 3)), np.ones((2, 3)))
    with pytest.raises(ValueError, match=r"dR|rotation"):
        state.rotate(dR)


def test_elementary_rotations_are_the_standard_matrices_and_agree_with_scipy():
    """rx, ry, rz are written out (for speed); they are the right-handed matrices of
    docs/model.md and equal scipy's rotation vectors to round-off."""
    from swarmctl.core.rotations import rx, ry, rz

    e = np.eye(3)
    np.testing.assert_allclose(rx(np.pi / 2) @ e[1], e[2], atol=1e-15)
    np.testing.assert_allclose(ry(np.pi / 2) @ e[2], e[0], atol=1e-15)
    np.testing.assert_allclose(rz(np.pi / 2) @ e[0], e[1], atol=1e-15)
    for angle in np.random.default_rng(3).uniform(-10, 10, 50):
        for k, R in enumerate((rx(angle), ry(angle), rz(angle))):
            np.testing.assert_allclose(R, Rotation.from_rotvec(angle * e[k]).as_matrix(), rtol=0, atol=1e-15)
