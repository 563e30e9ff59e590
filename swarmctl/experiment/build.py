"""From a resolved run spec to the simulation's inputs, and what one run gave.

``build`` turns a run's spec and seed material into the simulation's inputs (initial
state, goal, controller, stop rule, generators); a :class:`RunOutcome` is a run's result or
its failure. Runs are executed in groups by :mod:`swarmctl.experiment.batching`; plans of
many runs, their files and executors are in :mod:`swarmctl.experiment.campaign`.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

import numpy as np

from swarmctl.control import registry
from swarmctl.control.base import STOP_FIELDS
from swarmctl.core.disturbances import PositionNoise, ThrustPerturbation
from swarmctl.core.goals import Goal
from swarmctl.core.sampling import VECTOR_SAMPLERS
from swarmctl.core.swarm import SwarmState
from swarmctl.sim.loop import RunResult
from swarmctl.sim.runs import Disturbance, RunInputs
from swarmctl.sim.stop import StopRule

from .consistency import AXIS_INDEX
from .spec import ExperimentSpec


def _vectors(value, rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
    if isinstance(value, list):
        return np.array(value, dtype=float)
    return VECTOR_SAMPLERS[value.sample](rng, n, dim, **value.model_dump(exclude={"sample"}))


def _directions(vectors: np.ndarray) -> np.ndarray:
    """Unit rows. A sampler's scale says nothing about a direction, so a row whose squared norm
    under- or overflows (coordinates of 1e-300 or 1e300) is first divided by its largest
    coordinate; every other row is divided by its norm as before, to the bit."""
    with np.errstate(over="ignore", under="ignore"):  # what the check below is for
        norms = np.linalg.norm(vectors, axis=1, keepdims=True)
    bad = ~((norms[:, 0] > 0) & np.isfinite(norms[:, 0]))
    if bad.any():
        vectors, norms = vectors.copy(), norms.copy()
        with np.errstate(divide="ignore", invalid="ignore"):  # an all-zero row stays invalid: create says so
            vectors[bad] /= np.abs(vectors[bad]).max(axis=1, keepdims=True)
        norms[bad] = np.linalg.norm(vectors[bad], axis=1, keepdims=True)
    return vectors / norms


def _goal(spec: ExperimentSpec, rng: np.random.Generator, positions: np.ndarray) -> Goal:
    n, dim, goal = spec.swarm.n, spec.swarm.dim, spec.goal
    if goal.kind == "points":
        return Goal.points(_vectors(goal.targets, rng, n, dim))
    if goal.kind == "start":
        return Goal.points(positions)
    if goal.kind == "origin":
        return Goal.origin(n, dim)
    if goal.kind == "mean":
        return Goal.meet_mean(n, dim)
    if goal.kind == "agent":
        return Goal.meet_agent(n, goal.agent, dim)
    if goal.kind == "pair":
        return Goal.meet_pair(n, goal.agents[0], goal.agents[1], dim)
    if goal.kind == "coordinates":
        targets = [(t.agent, AXIS_INDEX[t.axis], t.value) for t in goal.targets]
        return Goal.coordinates(n, targets, dim)
    raise ValueError(f"Expected a known goal kind, got {goal.kind!r}")  # unreachable after validation


def build(spec: ExperimentSpec, spawn_key: tuple[int, int] = (0, 0)) -> RunInputs:
    """The simulation inputs of a run: its spec and its seed material.

    The run's ``SeedSequence(spec.seed, spawn_key=(grid_index, repetition))`` is split
    into three independent streams: the initial conditions (positions, then thrust,
    then goal targets), the controller, and the noise. Changing the controller or the
    noise therefore never changes the initial conditions, so controllers are compared
    on the same problems. ``seeding`` (docs/seeding.md) gives a stream marked ``common``
    the spawn key ``(0, repetition)``: the same at every grid point. With ``problem_seed`` set, the
    initial conditions come from ``SeedSequence(problem_seed)`` instead, the same for every run.
    """
    grid_index, repetition = spawn_key
    roots: dict[int, list[np.random.SeedSequence]] = {}

    def stream(mode: str, which: int) -> np.random.Generator:
        # common: grid point 0's stream at every grid point (docs/seeding.md); independent is
        # the stream it always was, to the bit
        point = 0 if mode == "common" else grid_index
        if point not in roots:
            roots[point] = np.random.SeedSequence(spec.seed, spawn_key=(point, repetition)).spawn(3)
        return np.random.default_rng(roots[point][which])

    seeding = spec.seeding
    initial, control, noise = stream(seeding.problems, 0), stream(seeding.controller, 1), stream(seeding.noise, 2)
    if spec.problem_seed is not None:
        initial = np.random.default_rng(np.random.SeedSequence(spec.problem_seed).spawn(3)[0])
    n, dim = spec.swarm.n, spec.swarm.dim
    positions = _vectors(spec.swarm.positions, initial, n, dim)
    thrust = _vectors(spec.swarm.thrust, initial, n, dim)
    if not isinstance(spec.swarm.thrust, list):
        thrust = spec.swarm.speed * _directions(thrust)
    goal = _goal(spec, initial, positions)
    c = spec.controller
    stop = StopRule(**c.model_dump(include=STOP_FIELDS))
    disturbances: list[Disturbance] = []
    if spec.noise.thrust_sigma > 0:
        disturbances.append(ThrustPerturbation(spec.noise.thrust_sigma))
    if spec.noise.position_sigma > 0:
        disturbances.append(PositionNoise(spec.noise.position_sigma))
    return RunInputs(SwarmState.create(positions, thrust), goal, registry.kind(c.kind).controller(c), stop, control,
                   tuple(disturbances), noise)


@dataclass(frozen=True)
class RunOutcome:
    """One run: its result (None if it failed), why it stopped, and what went wrong."""

    result: RunResult | None
    status: str
    message: str
    wall_seconds: float
    started_at: datetime
    error: str | None = None
