"""Thrust perturbations (eq. 36) and position noise: seeded, reproducible, and they let greedy escape."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarmctl.core.disturbances import PositionNoise, ThrustPerturbation
from swarmctl.experiment.build import build
from swarmctl.experiment.loader import load, load_experiment
from swarmctl.sim.loop import simulate

SPEC = Path(__file__).resolve().parents[1] / "experiments" / "perturbation.yaml"


def ten_agents(seed: int, sigma: float):
    spec = load(SPEC, [f"seed={seed}", f"noise.thrust_sigma={sigma}", "variants={}", "record.rerun=false"])
    p = build(spec)
    return simulate(p.state, p.goal, p.controller, p.stop, p.rng, disturbances=p.disturbances,
                    noise_rng=p.noise_rng)


@pytest.mark.parametrize("seed", range(10))
def test_ten_agents_reach_the_origin_with_perturbations(seed):
    result = ten_agents(seed, 0.1)
    assert result.status == "converged", result.message
    assert 2 * result.final_objective <= 1.0  # sum of squared errors <= 1 (docs/validation.md)


@pytest.mark.parametrize("seed", range(3))
def test_without_perturbations_greedy_stalls_and_says_where(seed):
    result = ten_agents(seed, 0.0)
    assert result.status == "stalled"
    assert f"stalled at objective {result.final_objective:.6g}" in result.message
    assert result.final_objective > 1.0


def test_perturbed_runs_are_reproducible_and_seed_dependent():
    a, b, c = ten_agents(4, 0.1), ten_agents(4, 0.1), ten_agents(5, 0.1)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.world_thrust, b.world_thrust)
    assert a.positions.shape != c.positions.shape or not np.allclose(a.positions, c.positions)


def test_thrust_perturbation_keeps_speeds_and_changes_directions():
    rng = np.random.default_rng(0)
    from swarmctl.core.swarm import SwarmState

    state = SwarmState.create(rng.normal(size=(5, 3)), rng.normal(size=(5, 3)) * 3)
    moved = ThrustPerturbation(0.2)(state, [np.random.default_rng(1)])
    np.testing.assert_allclose(np.linalg.norm(moved.thrust, axis=1), np.linalg.norm(state.thrust, axis=1))
    assert not np.allclose(moved.thrust, state.thrust)
    np.testing.assert_array_equal(moved.positions, state.positions)
    # the same draw by hand: (v + delta) / |v + delta| * |v| with delta ~ N(0, sigma^2 I)
    delta = 0.2 * np.random.default_rng(1).standard_normal((5, 3))
    expected = (state.thrust + delta) / np.linalg.norm(state.thrust + delta, axis=1, keepdims=True) \
        * np.linalg.norm(state.thrust, axis=1, keepdims=True)
    np.testing.assert_allclose(moved.thrust, expected, rtol=1e-14)
    assert ThrustPerturbation(0.0)(state, [rng]) is state


def test_position_noise_moves_positions_only():
    from swarmctl.core.swarm import SwarmState

    state = SwarmState.create(np.zeros((2000, 3)), np.ones((2000, 3)))
    moved = PositionNoise(0.3)(state, [np.random.default_rng(0)])
    assert moved.positions.std() == pytest.approx(0.3, rel=0.05)
    np.testing.assert_array_equal(moved.thrust, state.thrust)


def test_noise_has_its_own_stream():
    # Turning noise on must not change the initial conditions or the goal.
    quiet = build(load(SPEC, ["noise.thrust_sigma=0", "variants={}"]))
    noisy = build(load(SPEC, ["noise.thrust_sigma=0.3", "noise.position_sigma=0.1", "variants={}"]))
    np.testing.assert_array_equal(quiet.state.positions, noisy.state.positions)
    np.testing.assert_array_equal(quiet.state.thrust, noisy.state.thrust)
    assert len(noisy.disturbances) == 2 and len(quiet.disturbances) == 0


def test_position_noise_slows_but_does_not_prevent_convergence():
    # Fig. 7c: one problem (three agents, greedy), clean and under ten noise realizations.
    base = ["variants={}", "swarm.n=3", "swarm.thrust={sample: sphere}", "goal={kind: points}",
            "noise.thrust_sigma=0", "controller.tol=0.05", "seed=0"]
    clean = ten_agents_like(base)
    p = build(load(SPEC, base + ["noise.position_sigma=0.1"]))
    noisy = [simulate(p.state, p.goal, p.controller, p.stop, np.random.default_rng(0), disturbances=p.disturbances,
                      noise_rng=np.random.default_rng(1000 + k)) for k in range(10)]
    assert clean.status == "converged"
    assert all(r.status == "converged" for r in noisy), [r.message for r in noisy]
    assert np.mean([r.total_time for r in noisy]) > clean.total_time


def ten_agents_like(overrides):
    p = build(load(SPEC, overrides))
    return simulate(p.state, p.goal, p.controller, p.stop, p.rng, disturbances=p.disturbances,
                    noise_rng=p.noise_rng)


def test_negative_sigma_is_rejected():
    with pytest.raises(ValueError, match="sigma"):
        ThrustPerturbation(-0.1)
    from swarmctl.experiment.loader import SpecError

    with pytest.raises(SpecError) as info:
        load_experiment(SPEC, ["noise.thrust_sigma=-1"])
    assert "noise.thrust_sigma: expected a number >= 0.0, got -1" in str(info.value)
