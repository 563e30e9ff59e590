"""The batched Monte Carlo engine (swarmctl.sim.batch) reproduces the one-run engine run by run.

Each case builds the repetitions of one spec (``experiment.build``, one spawn key each), runs every
one through ``simulate`` and all of them through ``simulate_batch``, and compares: statuses, messages
and step counts identical, arrays within 1e-12 (in fact to the bit), each generator left where
``simulate`` leaves it. The cases stop at different steps (converged, stalled, max_steps, max_time
side by side), so the masks of finished runs are exercised. docs/batching.md.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import EXPERIMENTS

from swarmctl.control.feedback import Greedy, RandomRotation, best_rotation, best_rotations, random_increments
from swarmctl.core.disturbances import PositionNoise, ThrustPerturbation, _normals, _perturb_thrust
from swarmctl.core.goals import Goal, GoalBatch
from swarmctl.core.rotation_sampling import sample_rotations
from swarmctl.core.swarm import SwarmState
from swarmctl.experiment.build import build
from swarmctl.experiment.loader import load, load_experiment
from swarmctl.sim.batch import draws_randomness, identical_inputs, simulate_batch, supports_batch
from swarmctl.sim.loop import simulate
from swarmctl.sim.stop import StopRule

ARRAYS = ("time", "objective", "duration", "orientation", "positions", "world_thrust", "markers")


def problems(path: str, overrides: list[str], runs: int, grid_index: int = 0):
    """``runs`` repetitions of a spec; ``path`` may name a variant, ``"spec.yaml:variant"``."""
    path, _, variant = path.partition(":")
    if variant:
        spec = dict(load_experiment(EXPERIMENTS / path, overrides).runs)[variant]
    else:
        spec = load(EXPERIMENTS / path, overrides + ["variants={}"])
    return [build(spec, (grid_index, repetition)) for repetition in range(runs)]


def one_run(p):
    return simulate(p.state, p.goal, p.controller, p.stop, p.rng, disturbances=p.disturbances,
                    noise_rng=p.noise_rng)


def generator_states(batch) -> list:
    return [(p.rng.bit_generator.state, p.noise_rng.bit_generator.state) for p in batch]


def assert_same_runs(path: str, overrides: list[str], runs: int, grid_index: int = 0) -> list[str]:
    """Compare the two engines on these runs; return the statuses (for the caller's checks)."""
    ones, batch = problems(path, overrides, runs, grid_index), problems(path, overrides, runs, grid_index)
    expected = [one_run(p) for p in ones]
    got = simulate_batch(batch, share_identical=False)
    assert len(got) == len(expected)
    for i, (a, b) in enumerate(zip(expected, got, strict=True)):
        assert (b.status, b.message, b.steps) == (a.status, a.message, a.steps), f"run {i}"
        for name in ARRAYS:
            x, y = getattr(a, name), getattr(b, name)
            assert x.shape == y.shape, (i, name)
            np.testing.assert_allclose(y, x, rtol=0, atol=1e-12, err_msg=f"run {i}: {name}")
        assert dict(b.metrics) == dict(a.metrics)
    # Every run drew what its one-run twin drew, and nothing after it stopped.
    assert generator_states(batch) == generator_states(ones)
    return [r.status for r in expected]


#: name: (spec[:variant], overrides, runs, grid index, the statuses the runs end with)
CASES = {
    # thrust perturbations (eq. 36) off and on; the unperturbed runs stall at different steps
    "perturbation-unperturbed": ("perturbation.yaml", ["noise.thrust_sigma=0"], 4, 0, {"stalled"}),
    "perturbation-perturbed": ("perturbation.yaml", [], 4, 0, {"converged"}),
    # thrust and position noise together, on another grid point's streams
    "perturbation-both-noises": ("perturbation.yaml", ["noise.position_sigma=0.01", "controller.max_steps=600"], 3, 7,
                                 {"converged", "max_steps"}),
    # fig7d's perturbed runs cut at 620 steps: some converge, the others reach max_steps
    "fig7d-max-steps": ("paper/fig7d.yaml", ["controller.max_steps=620"], 5, 0, {"converged", "max_steps"}),
    # random rotations, both samplers
    "fig7b-random-haar": ("paper/fig7b.yaml:random", ["controller.max_steps=900"], 4, 0, {"converged", "max_steps"}),
    "fig7b-random-xyx": ("paper/fig7b.yaml:random", ["variants.random.controller.sampler=euler-xyx",
                                                     "controller.max_steps=600", "controller.tol=1e-2"], 4, 0,
                         {"converged", "max_steps"}),
    "fig7b-greedy": ("paper/fig7b.yaml", [], 5, 0, {"converged"}),
    # position noise (Fig. 7c): the noisy runs converge at different steps
    "fig7c-noisy": ("paper/fig7c.yaml", [], 4, 0, {"converged"}),
    # the other goal maps: centering (mean), differences (agent), and planar swarms
    "meet-mean": ("meet_mean.yaml", ["controller.max_steps=300"], 3, 0, {"converged", "max_steps"}),
    "chase-perturbed": ("chase.yaml", ["controller.max_steps=300", "noise.thrust_sigma=0.05"], 3, 0,
                        {"converged", "max_steps"}),
    "planar": ("planar.yaml:meet", ["swarm.n=4"], 3, 0, {"stalled"}),
    "planar-perturbed": ("planar.yaml:meet", ["swarm.n=3", "noise.thrust_sigma=0.1", "controller.max_steps=150"], 3, 0,
                         {"max_steps"}),
}


@pytest.mark.parametrize("case", CASES)
def test_batch_reproduces_the_one_run_engine(case):
    path, overrides, runs, grid_index, statuses = CASES[case]
    assert set(assert_same_runs(path, overrides, runs, grid_index)) == statuses


def test_runs_that_stop_in_different_ways_in_one_batch():
    # fig7c's noisy runs with a stall window, a time limit and a step limit: every stop rule in one batch.
    statuses = assert_same_runs("paper/fig7c.yaml", ["controller.stall_steps=150", "controller.stall_rtol=0",
                                                     "controller.max_time=45", "controller.max_steps=240"], 12)
    assert set(statuses) == {"converged", "stalled", "max_steps", "max_time"}, statuses


def test_max_time_cuts_the_last_step():
    statuses = assert_same_runs("paper/fig7b.yaml", ["controller.max_time=40"], 4)
    assert "max_time" in statuses and "converged" in statuses, statuses


def test_a_batch_of_one():
    assert_same_runs("paper/fig7d.yaml", [], 1)


def test_a_deterministic_variant_gives_identical_runs():
    # fig7d unperturbed: problem_seed's initial conditions for every run and a controller that draws nothing.
    batch = problems("paper/fig7d.yaml", ["noise.thrust_sigma=0"], 4)
    assert identical_inputs(batch)
    reference = one_run(problems("paper/fig7d.yaml", ["noise.thrust_sigma=0"], 1)[0])
    for share in (True, False):
        got = simulate_batch(problems("paper/fig7d.yaml", ["noise.thrust_sigma=0"], 4), share_identical=share)
        for result in got:
            assert (result.status, result.message, result.steps) == (reference.status, reference.message,
                                                                     reference.steps)
            for name in ARRAYS:
                np.testing.assert_array_equal(getattr(result, name), getattr(reference, name))
        assert got[0].positions is not got[1].positions  # each run owns its arrays
    assert reference.status == "stalled"


def test_identical_inputs_needs_equal_inputs_and_no_randomness():
    assert not identical_inputs(problems("paper/fig7d.yaml", [], 3))  # thrust noise draws
    assert not identical_inputs(problems("paper/fig7b.yaml", [], 3))  # different initial conditions
    # same initial conditions, but random rotations draw
    assert not identical_inputs(problems("paper/fig7c.yaml", ["noise.position_sigma=0", "controller={kind: random}"],
                                         3))
    assert identical_inputs(problems("paper/fig7c.yaml", ["noise.position_sigma=0"], 3))
    assert identical_inputs(problems("paper/fig7c.yaml", ["noise.position_sigma=0"], 1))
    assert not draws_randomness(Greedy.of(solver="exact"), (ThrustPerturbation(0.0), PositionNoise(0.0)))
    assert draws_randomness(Greedy.of(solver="nelder-mead"))
    assert draws_randomness(RandomRotation())
    assert draws_randomness(Greedy.of(solver="exact"), (PositionNoise(0.1),))


def test_supports_batch():
    assert supports_batch(Greedy.of(solver="exact"), (ThrustPerturbation(0.1), PositionNoise(0.1)))
    assert supports_batch(RandomRotation.of(sampler="euler-xyx"))
    assert not supports_batch(Greedy.of(solver="nelder-mead"))
    assert not supports_batch(Greedy.of(solver="exact"), (lambda state, rng: state,))
    assert not supports_batch(problems("paper/fig7b.yaml:lp_select", [], 1)[0].controller)


def test_a_batch_holds_runs_of_one_spec():
    mixed = problems("paper/fig7b.yaml", [], 2) + problems("paper/fig7b.yaml", ["controller.tol=1e-3"], 1)
    with pytest.raises(ValueError, match=r"^Expected runs of one spec in a batch, got run 2 with another stop rule"):
        simulate_batch(mixed)
    searching = problems("paper/fig7b.yaml", ["controller.solver=nelder-mead"], 2)
    with pytest.raises(ValueError, match=r"^Expected a controller and disturbances with a batched step"):
        simulate_batch(searching)
    other_goal = problems("paper/fig7b.yaml", [], 1) + problems("paper/fig7b.yaml", ["goal={kind: mean}"], 1)
    with pytest.raises(ValueError, match=r"^Expected goals that differ only in their targets d, got goal 1"):
        simulate_batch(other_goal)
    assert simulate_batch([]) == []


def test_on_step_sees_every_step_and_the_largest_objective():
    seen = []
    batch = problems("paper/fig7b.yaml", [], 3)
    results = simulate_batch(batch, on_step=lambda step, value: seen.append((step, value)))
    assert [s for s, _ in seen] == list(range(1, max(r.steps for r in results) + 1))
    last = max(results, key=lambda r: r.steps)
    assert seen[-1][1] == last.final_objective


# --- the building blocks: each row as its one-run form, to the bit ------------------------------


def test_batched_draws_are_each_runs_own_draws():
    for sampler in ("haar", "euler-xyx"):
        mine, theirs = [np.random.default_rng(s) for s in range(6)], [np.random.default_rng(s) for s in range(6)]
        got = random_increments(sampler, mine)
        expected = np.stack([sample_rotations(sampler, 1, rng)[0] for rng in theirs])
        np.testing.assert_array_equal(got, expected)
        assert [r.bit_generator.state for r in mine] == [r.bit_generator.state for r in theirs]
    mine, theirs = [np.random.default_rng(s) for s in range(4)], [np.random.default_rng(s) for s in range(4)]
    np.testing.assert_array_equal(_normals(mine, (5, 3)), np.stack([r.standard_normal((5, 3)) for r in theirs]))
    assert [r.bit_generator.state for r in mine] == [r.bit_generator.state for r in theirs]


def test_batched_disturbances_match_the_one_run_ones():
    rng = np.random.default_rng(3)
    states = [SwarmState.create(rng.normal(size=(6, 3)), rng.normal(size=(6, 3))) for _ in range(4)]
    X, V = np.stack([s.positions for s in states]), np.stack([s.thrust for s in states])
    for disturbance in (ThrustPerturbation(0.3), PositionNoise(0.2)):
        X2, V2 = disturbance.batch(X, V, [np.random.default_rng(s) for s in range(4)])
        ones = [disturbance(s, np.random.default_rng(i)) for i, s in enumerate(states)]
        np.testing.assert_array_equal(X2, np.stack([s.positions for s in ones]))
        np.testing.assert_array_equal(V2, np.stack([s.thrust for s in ones]))
    assert ThrustPerturbation(0.0).batch(X, V, [])[1] is V


def test_a_thrust_perturbed_to_zero_is_kept():
    v = np.array([[[1.0, 2.0, 2.0], [0.0, 3.0, 4.0]]])
    delta = np.array([[[-1.0, -2.0, -2.0], [0.0, 1.0, 0.0]]])
    moved = _perturb_thrust(v, delta)
    np.testing.assert_array_equal(moved[0, 0], v[0, 0])  # v + delta = 0: no direction to keep the speed along
    np.testing.assert_allclose(moved[0, 1], [0.0, 4 * 5 / np.hypot(4, 4), 4 * 5 / np.hypot(4, 4)])


def goals_of(kind: str, rng: np.random.Generator, n: int = 5) -> list[Goal]:
    make = {
        "points": lambda: Goal.points(rng.normal(size=(n, 3))),
        "origin": lambda: Goal.origin(n),
        "mean": lambda: Goal.meet_mean(n),
        "agent": lambda: Goal.meet_agent(n, 2),
        "pair": lambda: Goal.meet_pair(n, 0, 3),
        "coordinates": lambda: Goal.coordinates(n, [(0, 0, rng.normal()), (1, 2, rng.normal()), (4, 1, 0.5)]),
    }[kind]
    return [make() for _ in range(4)]


@pytest.mark.parametrize("n", [5, 37])  # 37: sums long enough for numpy's pairwise summation
@pytest.mark.parametrize("kind", ["points", "origin", "mean", "agent", "pair", "coordinates"])
def test_goal_batch_matches_each_goal(kind, n):
    rng = np.random.default_rng(11)
    goals = goals_of(kind, rng, n)
    batch = GoalBatch.of(goals)
    X, W = rng.normal(size=(4, n, 3)), rng.normal(size=(4, n, 3))
    W[1] = 1.0  # a common velocity: the meeting goals see no motion and give tau = 0
    np.testing.assert_array_equal(batch.objective(X), [g.objective(x) for g, x in zip(goals, X, strict=True)])
    np.testing.assert_array_equal(batch.residual(X), np.stack([g.residual(x) for g, x in zip(goals, X, strict=True)]))
    np.testing.assert_array_equal(batch.optimal_step(X, W),
                                  [g.optimal_step(x, w) for g, x, w in zip(goals, X, W, strict=True)])
    np.testing.assert_array_equal(batch.take(np.array([3, 1])).d, batch.d[[3, 1]])


def test_best_rotations_match_best_rotation_reflections_included():
    rng = np.random.default_rng(5)
    R, V = rng.normal(size=(200, 4, 3)), rng.normal(size=(200, 4, 3))
    got = best_rotations(R, V)
    expected = np.stack([best_rotation(r, v) for r, v in zip(R, V, strict=True)])
    np.testing.assert_array_equal(got, expected)
    flipped = np.linalg.det(np.linalg.svd(R.transpose(0, 2, 1) @ V)[0]) * np.linalg.det(
        np.linalg.svd(R.transpose(0, 2, 1) @ V)[2]) < 0
    assert flipped.any() and not flipped.all()  # both branches of the reflection fix were taken
    np.testing.assert_allclose(np.linalg.det(got), 1.0, atol=1e-12)
    planar = rng.normal(size=(20, 3, 2)), rng.normal(size=(20, 3, 2))
    np.testing.assert_array_equal(best_rotations(*planar),
                                  np.stack([best_rotation(r, v) for r, v in zip(*planar, strict=True)]))


def test_stop_rule_messages_match_for_a_run_without_steps():
    # A run that starts converged stops at step 0 in both engines with the same words.
    state = SwarmState.create(np.zeros((3, 3)), np.eye(3))
    runs = [type("Run", (), dict(state=state, goal=Goal.origin(3), controller=Greedy(), stop=StopRule(),
                                 rng=np.random.default_rng(0), disturbances=(), noise_rng=None))()]
    (result,) = simulate_batch(runs)
    expected = simulate(state, Goal.origin(3), Greedy(), StopRule(), np.random.default_rng(0))
    assert (result.status, result.message, result.steps) == (expected.status, expected.message, 0)
