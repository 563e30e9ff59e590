"""Feedback controllers: random rotations, the faithful Nelder–Mead greedy, and how they compare."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import octant_state, run_controller

from swarmctl.control.feedback import Greedy, RandomRotation, best_rotation
from swarmctl.core.goals import Goal
from swarmctl.core.rotations import is_rotation
from swarmctl.sim.loop import simulate
from swarmctl.sim.stop import StopRule


def problem(seed: int, n: int = 3):
    """The reference code's setting: positions randn*5, goals randn*2, thrust rand normalized."""
    rng = np.random.default_rng(seed)
    return octant_state(rng, n), Goal.points(rng.normal(size=(n, 3)) * 2)


def well_conditioned(count: int, limit: float = 10.0) -> list[int]:
    """The first seeds whose thrust matrix has condition number below ``limit``.

    Positive-octant thrusts are often nearly parallel; on such problems every method
    crawls and the comparison measures the conditioning, not the rotation choice.
    """
    seeds = [s for s in range(200) if np.linalg.cond(problem(s)[0].thrust) < limit]
    return seeds[:count]


def run(controller, seed, tol=1e-4, max_steps=20000, stall_steps=200):
    state, goal = problem(seed)
    return run_controller(state, goal, controller, StopRule(tol=tol, max_steps=max_steps, stall_steps=stall_steps),
                          rng=100 + seed)


@pytest.mark.parametrize("controller", [RandomRotation.of(sampler="haar"), RandomRotation.of(sampler="euler-xyx"),
                                        Greedy.of(solver="nelder-mead", mode=1),
                                        Greedy.of(solver="nelder-mead", mode=2),
                                        Greedy.of(solver="nelder-mead", mode=3), Greedy.of(solver="exact")],
                         ids=["random-haar", "random-euler", "nm-1", "nm-2", "nm-3", "exact"])
def test_every_method_decreases_the_objective_monotonically(controller):
    result = run(controller, seed=well_conditioned(1)[0], tol=1e-3, max_steps=3000)
    assert np.all(np.diff(result.objective) <= 1e-12 * result.objective[0])
    # Mode 1 (one angle per step, about x or y in turn) is a weak search that may stall
    # early; the others get close to the goal.
    assert result.final_objective < (0.5 if controller.name == "greedy" and controller.config.mode == 1 else 0.01) \
        * result.initial_objective
    assert all(is_rotation(R, atol=1e-12) for R in result.orientation)


def test_random_rotations_need_clearly_more_time_than_greedy():
    # Paper Fig. 7b: "method (i) takes about twice as long to converge".
    random_time, greedy_time = [], []
    for seed in well_conditioned(10):
        r = run(RandomRotation.of(sampler="haar"), seed)
        g = run(Greedy.of(solver="exact"), seed)
        assert r.status == "converged" and g.status == "converged", (seed, r.message, g.message)
        random_time.append(r.total_time)
        greedy_time.append(g.total_time)
    ratio = np.sum(random_time) / np.sum(greedy_time)
    assert ratio > 1.3, ratio
    # The per-problem ratio is above 1 on most problems, not only on average.
    assert np.mean(np.array(random_time) > np.array(greedy_time)) >= 0.7


def test_exact_rate_beats_nelder_mead_at_every_visited_state():
    state, goal = problem(well_conditioned(3)[2])
    nm = Greedy.of(solver="nelder-mead", mode=3)
    result = simulate(state, goal, nm, StopRule(tol=1e-3, max_steps=300), np.random.default_rng(0))
    thrust = state.thrust
    checked = 0
    for k in range(result.steps):
        x, R_next = result.positions[k], result.orientation[k + 1]
        r = goal.residual(x)
        exact = best_rotation(r, thrust)
        rate_exact = float(np.sum(r * (thrust @ exact.T)))
        rate_nm = float(np.sum(r * (thrust @ R_next.T)))
        assert rate_exact >= rate_nm - 1e-9 * max(1.0, abs(rate_exact)), k
        checked += 1
    assert checked == result.steps > 10


def test_nelder_mead_mode_1_alternates_x_and_y():
    state, goal = problem(2)
    controller = Greedy.of(solver="nelder-mead", mode=1)
    controller.reset(state, goal, np.random.default_rng(0))
    first = state.orientation.T @ controller(state, goal)[0].orientation  # the increment
    second = state.orientation.T @ controller(state, goal)[0].orientation
    # an Rx increment fixes the x axis, an Ry increment the y axis
    np.testing.assert_allclose(first @ [1, 0, 0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(second @ [0, 1, 0], [0, 1, 0], atol=1e-12)


def test_feedback_controllers_are_deterministic():
    for make in (lambda: RandomRotation.of(sampler="haar"), lambda: Greedy.of(solver="nelder-mead", mode=3)):
        a = run(make(), seed=4, tol=1e-2, max_steps=100)
        b = run(make(), seed=4, tol=1e-2, max_steps=100)
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.objective, b.objective)


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match="solver"):
        Greedy.of(solver="fminsearch")
    with pytest.raises(ValueError, match="mode"):
        Greedy.of(solver="nelder-mead", mode=4)
    with pytest.raises(ValueError, match="sampler"):
        RandomRotation.of(sampler="sobol")
