"""How fast exact greedy brings three agents to fixed goals: the zig-zag law of
``theory.greedy_rate`` (docs/greedy.md#how-fast), by hand and against whole runs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import run_controller

from swarmctl.control import Greedy
from swarmctl.core.goals import Goal
from swarmctl.core.swarm import SwarmState
from swarmctl.sim.stop import StopRule
from swarmctl.theory.greedy_rate import predicted_steps, thrust_condition, zigzag_contraction


def test_condition_and_factor_by_hand():
    eps = 0.1
    assert thrust_condition(np.diag([1.0, 1.0, eps])) == pytest.approx((2 + eps**2) / eps**2, rel=1e-12)
    assert thrust_condition(np.eye(3)) == pytest.approx(3.0)  # the best three thrusts can do
    assert zigzag_contraction(3.0) == pytest.approx(0.25)
    coplanar = np.array([[1.0, 0, 0], [0, 1, 0], [0.6, 0.8, 0]])
    assert math.isinf(thrust_condition(coplanar)) and zigzag_contraction(math.inf) == 1.0
    assert math.isinf(predicted_steps(10.0, 1e-6, coplanar))
    assert predicted_steps(1e-7, 1e-6, coplanar) == 0.0
    # ((k - 1) / (k + 1))^2 per step from V0 = 1 to 1e-6 at k = 3: log(1e6) / log(4) steps.
    assert predicted_steps(1.0, 1e-6, np.eye(3)) == pytest.approx(math.log(1e6) / math.log(4))


def nearly_coplanar(height):
    """Unit thrusts along x, y and (1, 1, height): nearly coplanar for a small height, a slow
    problem (kappa 1204 at 0.1, 304 at 0.2)."""
    v = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, height]])
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@pytest.mark.parametrize(("seed", "height"), [(0, 0.1), (1, 0.2), (2, 0.15)])
def test_late_factor_and_steps_are_the_zigzag_law(seed, height):
    """A run settles into the zig-zag: V falls by ((kappa - 1) / (kappa + 1))^2 each step (to 2 % of
    1 - rho), the held orientation turns by a half-turn each step, nearly back to where it was two steps
    before, and the steps to tol
    are the prediction from the start to within 25 %."""
    rng = np.random.default_rng(seed)
    thrust = nearly_coplanar(height)
    state = SwarmState.create(5 * rng.normal(size=(3, 3)), thrust)
    goal = Goal.points(2 * rng.normal(size=(3, 3)))
    result = run_controller(state, goal, Greedy(), StopRule(tol=1e-6, max_steps=50_000, stall_steps=50_001), rng)
    assert result.status == "converged", result.message
    kappa = thrust_condition(thrust)
    assert 100 < kappa < 2000  # slow, but affordable here
    v = result.objective
    late = v[1:] / v[:-1]
    late = late[len(late) // 2:]
    assert abs((1 - np.median(late)) / (1 - zigzag_contraction(kappa)) - 1) < 0.02
    R = result.orientation[len(v) // 2:]
    turn = np.arccos(np.clip((np.einsum("kij,kij->k", R[1:], R[:-1]) - 1) / 2, -1, 1))
    back = np.median(np.abs(R[2:] - R[:-2]).max(axis=(1, 2)))
    assert np.median(turn) > np.pi - 1e-3 and back < 0.1  # a half-turn moves some entry by >= 1
    assert 0.75 < result.steps / predicted_steps(v[0], 1e-6, thrust) < 1.25
