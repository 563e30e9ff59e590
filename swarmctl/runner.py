"""From a validated spec to runs, and from runs to files.

``build`` turns a spec and a seed into the simulation's inputs (initial state, goal,
controller, stop rule, generator); ``execute`` runs one of them and never raises
(a failure is a ``failed`` row with its traceback); ``run_experiment`` writes the
outputs at the edge::

    results/<experiment>/
        manifest.json         resolved spec, spec hash, versions, host, times
        runs.parquet          one row per run
        steps.parquet         one row per run and control step
        trajectories.parquet  one row per run, step and agent
        recordings/<run_key>.rrd
"""

from __future__ import annotations

import hashlib
import time
import traceback
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

import numpy as np

from . import sampling
from .controllers.base import Controller
from .goals import Goal
from .model import SwarmState
from .perturb import PositionNoise, ThrustPerturbation
from .simulate import Disturbance, RunResult, StopRule, simulate
from .spec import AXES, ExperimentSpec


@dataclass(frozen=True)
class Problem:
    """Everything ``simulate`` needs for one run."""

    state: SwarmState
    goal: Goal
    controller: Controller
    stop: StopRule
    rng: np.random.Generator
    disturbances: tuple[Disturbance, ...] = ()
    noise_rng: np.random.Generator | None = None


def run_key(spec: ExperimentSpec) -> str:
    """Hash of the fully resolved run config and its seed (stable across machines and Pythons)."""
    payload = f'{{"spec":{spec.canonical_json()},"seed":{spec.seed}}}'
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def _vectors(value, rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
    if isinstance(value, list):
        return np.array(value, dtype=float)
    params = value.model_dump(exclude={"sample"})
    return sampling.SAMPLERS[value.sample](rng, n, dim, **params)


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
    if goal.kind == "coordinates":
        targets = [(t.agent, AXES[t.axis], t.value) for t in goal.targets]
        return Goal.coordinates(n, targets, dim)
    raise ValueError(f"Expected a known goal kind, got {goal.kind!r}")  # unreachable after validation


def _greedy(c):
    from .controllers.feedback import Greedy

    return Greedy(solver=c.solver, mode=c.mode)


def _random(c):
    from .controllers.feedback import RandomRotation

    return RandomRotation(sampler=c.sampler)


def _lp(c):
    from .controllers.openloop import LPPlan

    return LPPlan(sampler=c.sampler, rotations=c.rotations, order=c.order)


def _lp_select(c):
    from .controllers.lp_select import LPSelect

    return LPSelect(sampler=c.sampler, candidates=c.candidates, min_step=c.min_step, max_resolves=c.max_resolves)


def _orbit(c):
    from .controllers.orbit import Orbit

    return Orbit(sequence=c.sequence, axis=c.axis, rate=c.rate, cycles=c.cycles, frame=c.frame,
                 substeps=c.substeps)


def _steer(c):
    from .controllers.steer import SteerOne

    return SteerOne()


def _optimal(c):
    from .controllers.optimal import OptimalPlan

    return OptimalPlan(mode=c.mode, solver=c.solver)


#: controller kind -> factory from its validated spec section
CONTROLLERS: dict[str, Callable[..., Controller]] = {
    "greedy": _greedy,
    "random": _random,
    "lp": _lp,
    "lp_select": _lp_select,
    "orbit": _orbit,
    "steer": _steer,
    "optimal": _optimal,
}


def build(spec: ExperimentSpec) -> Problem:
    """The simulation inputs of a spec.

    The root seed is split into three independent streams (``SeedSequence.spawn``):
    the initial conditions (positions, then thrust, then goal targets), the
    controller, and the noise. Changing the controller or the noise therefore never
    changes the initial conditions, so controllers are compared on the same problems.
    """
    initial, control, noise = (np.random.default_rng(s) for s in np.random.SeedSequence(spec.seed).spawn(3))
    n, dim = spec.swarm.n, spec.swarm.dim
    positions = _vectors(spec.swarm.positions, initial, n, dim)
    thrust = _vectors(spec.swarm.thrust, initial, n, dim)
    if not isinstance(spec.swarm.thrust, list):
        thrust = spec.swarm.speed * thrust / np.linalg.norm(thrust, axis=1, keepdims=True)
    goal = _goal(spec, initial, positions)
    c = spec.controller
    stop = StopRule(tol=c.tol, max_steps=c.max_steps, max_time=c.max_time,
                    stall_steps=c.stall_steps, stall_rtol=c.stall_rtol)
    disturbances: list[Disturbance] = []
    if spec.noise.thrust_sigma > 0:
        disturbances.append(ThrustPerturbation(spec.noise.thrust_sigma))
    if spec.noise.position_sigma > 0:
        disturbances.append(PositionNoise(spec.noise.position_sigma))
    return Problem(SwarmState.create(positions, thrust), goal, CONTROLLERS[c.kind](c), stop, control,
                   tuple(disturbances), noise)


@dataclass(frozen=True)
class RunOutcome:
    """One run: its identity, its result (None if it failed) and what went wrong."""

    key: str
    variant: str | None
    spec: ExperimentSpec
    result: RunResult | None
    status: str
    message: str
    wall_seconds: float
    started_at: datetime
    error: str | None = None


def execute(spec: ExperimentSpec, on_step: Callable[[int, float], None] | None = None,
            variant: str | None = None) -> RunOutcome:
    """Run one (variant's) spec. An exception inside the run is caught and reported as ``failed``."""
    key = run_key(spec)
    started_at = datetime.now(timezone.utc)
    start = time.perf_counter()
    try:
        problem = build(spec)
        result = simulate(problem.state, problem.goal, problem.controller, problem.stop, problem.rng, on_step,
                          problem.disturbances, problem.noise_rng)
    except Exception as exc:  # a failed run is data; the others go on
        return RunOutcome(key, variant, spec, None, "failed", f"{type(exc).__name__}: {exc}",
                          time.perf_counter() - start, started_at, traceback.format_exc())
    return RunOutcome(key, variant, spec, result, result.status, result.message, time.perf_counter() - start,
                      started_at)


class OutputConflict(Exception):
    """The output directory holds results of a different spec."""


def check_target(out_dir: Path, spec: ExperimentSpec, force: bool) -> None:
    """Refuse to mix the results of two different specs in one directory (unless ``force``)."""
    import json

    manifest = out_dir / "manifest.json"
    if force or not manifest.is_file():
        return
    try:
        existing = json.loads(manifest.read_text()).get("spec_hash")
    except (OSError, ValueError):
        existing = None
    if existing != spec.spec_hash():
        raise OutputConflict(
            f"--out: {out_dir} holds results of another spec (spec hash {existing}, this one "
            f"{spec.spec_hash()}); expected an empty directory or one of the same spec, "
            "pass --force to replace them or choose another --out"
        )


def _remove_stale(out_dir: Path, keep: set[str], trajectories: bool) -> None:
    """After a forced replacement, drop outputs of the old spec that this one did not write."""
    for recording in (out_dir / "recordings").glob("*.rrd"):
        if recording.stem not in keep:
            recording.unlink()
    if not trajectories:
        (out_dir / "trajectories.parquet").unlink(missing_ok=True)


def write_outputs(out_dir: Path, spec: ExperimentSpec, outcomes: list[RunOutcome], *, source: str,
                  overrides: list[str], started_at: datetime) -> None:
    """Write tables, recordings and the manifest, each file atomically (manifest last).

    ``spec`` is the whole experiment (with its variants); each outcome carries the
    resolved spec of its run.
    """
    from .record import tables
    from .record.manifest import build_manifest, write_manifest
    from .record.rerun import write_recording

    rows = []
    steps, trajectories = [], []
    for outcome in outcomes:
        result = outcome.result
        rows.append(tables.RunRow(
            run_key=outcome.key, experiment=spec.experiment, variant=outcome.variant, spec_hash=spec.spec_hash(),
            seed=outcome.spec.seed, controller=outcome.spec.controller.kind, goal=outcome.spec.goal.kind,
            n_agents=outcome.spec.swarm.n, dim=outcome.spec.swarm.dim, status=outcome.status,
            message=outcome.message, steps=result.steps if result else 0,
            total_time=result.total_time if result else float("nan"),
            initial_objective=result.initial_objective if result else float("nan"),
            final_objective=result.final_objective if result else float("nan"),
            wall_seconds=outcome.wall_seconds, started_at=outcome.started_at, error=outcome.error,
            metrics=dict(result.metrics) if result else {},
        ))
        if result is None:
            continue
        steps.append(tables.steps_table(outcome.key, result))
        if outcome.spec.record.trajectories:
            trajectories.append(tables.trajectories_table(outcome.key, result))
        if outcome.spec.record.rerun:
            write_recording(out_dir / "recordings" / f"{outcome.key}.rrd", result, run_key=outcome.key,
                            experiment=spec.experiment if outcome.variant is None
                            else f"{spec.experiment} [{outcome.variant}]", description=spec.description)
    import pyarrow as pa

    tables.write_table(out_dir / "runs.parquet", tables.runs_table(rows))
    tables.write_table(out_dir / "steps.parquet",
                       pa.concat_tables(steps) if steps else tables.empty(tables.STEPS_SCHEMA))
    if any(o.spec.record.trajectories for o in outcomes):
        tables.write_table(out_dir / "trajectories.parquet", pa.concat_tables(trajectories)
                           if trajectories else tables.empty(tables.TRAJECTORIES_SCHEMA))
    manifest = build_manifest(spec=spec.model_dump(mode="json"), spec_hash=spec.spec_hash(), source=source,
                              overrides=overrides, run_keys=[o.key for o in outcomes], started_at=started_at,
                              finished_at=datetime.now(timezone.utc))
    write_manifest(out_dir / "manifest.json", manifest)
    _remove_stale(out_dir, {o.key for o in outcomes if o.result is not None and o.spec.record.rerun},
                  any(o.spec.record.trajectories for o in outcomes))
