"""What a worker executes: a group of runs of one spec (a batch, or a run alone), their files, and
their records, written last (``finish``), so that a run is done exactly when its record exists.

Any process runs it (inline, a pool worker, a Dask worker): :func:`run_group` loads the jobs'
plugins, :func:`run_batch` builds and advances the runs (``swarmctl.sim.loop.simulate_runs``) and
writes each one's outputs through the store. :mod:`swarmctl.experiment.campaign` only plans,
submits and collects; :mod:`swarmctl.experiment.batching` says which runs form a group.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from datetime import UTC, datetime

from swarmctl.io import tables
from swarmctl.io.store import ResultsDir
from swarmctl.sim.loop import simulate_runs
from swarmctl.sim.runs import NotBatchable, identical_inputs
from swarmctl.sim.stop import FAILED

from . import plugins
from .build import RunOutcome, build
from .spec import RECORDING_AGENTS, RECORDING_POINTS, ExperimentSpec
from .sweep import resolved_values


def run_group(jobs: list[dict], on_step: Callable[[int, float], None] | None = None) -> list[dict]:
    """What a worker executes: ``run_batch``, once the jobs' plugins are loaded (a fresh process has none)."""
    plugins.load_recorded(jobs[0]["plugins"])
    return run_batch(jobs, on_step)


def run_recorders(spec: ExperimentSpec, store: ResultsDir, key: str, recording: bool):
    """The run's frame recorders: a sample for its Rerun recording, then its streamed trajectories."""
    from swarmctl.sim.frames import FrameRecorder, sample_agents, stride

    n, steps = spec.swarm.n, spec.controller.max_steps
    shown = writer = None
    if recording:
        agents = sample_agents(n, RECORDING_AGENTS)
        m = n if agents is None else len(agents)
        shown = FrameRecorder(stride(m, steps, RECORDING_POINTS), agents)
    if spec.record.trajectories:
        writer = store.trajectory_writer(key, n, spec.record.stride(n, spec.controller.max_steps))
    return shown, writer


def _recorded_goal(spec: ExperimentSpec, result):
    """The run's goal, for its agents table, meeting point and recording: a points goal (and
    ``start``) from the targets it drew (its markers), the others from the spec alone."""
    from swarmctl.core.goals import Goal

    from .build import _goal

    if spec.goal.kind in ("points", "start"):
        return Goal.points(result.markers)
    return _goal(spec, None, None)  # type: ignore[arg-type]  # the spec-only kinds read neither


def finish(store: ResultsDir, job: dict, spec: ExperimentSpec, outcome: RunOutcome, shown, writer,
           engine: str = "single", batch_size: int = 1) -> dict:
    """Write a run's outputs and, last, its record (which marks it done); return the record.

    ``shown`` and ``writer`` are the run's recording sample and trajectory stream (or None);
    ``engine`` and ``batch_size`` say how it was computed (``swarmctl.experiment.batching``).
    """
    key = job["key"]
    result = outcome.result
    error = outcome.error
    status, message = outcome.status, outcome.message
    if result is not None:
        try:
            store.write_part(key, "steps", tables.steps_table(key, result))
            goal = _recorded_goal(spec, result)
            store.write_part(key, "goals", tables.goals_table(key, result, goal))
            store.write_part(key, "agents", tables.agents_table(key, result, goal))
            if writer is not None:
                writer.close()
                writer = None
        except Exception as exc:  # noqa: BLE001 - the run is fine, its files are not: record why
            status, message, error = FAILED, f"writing outputs: {type(exc).__name__}: {exc}", traceback.format_exc()
    if writer is not None:
        writer.abort()
    written = result is not None and status != FAILED
    if result is not None and written and shown is not None:
        # The recording is a view of the run, not its result: if it cannot be written the
        # run keeps its status, and its message says why there is no recording.
        try:
            from swarmctl.io.recording import write_recording  # rerun-sdk loads slowly; only when recording

            write_recording(store.recordings / f"{key}.rrd", result, run_key=key, experiment=spec.experiment,
                            description=spec.description, variant=job["variant"], grid_index=job["grid_index"],
                            repetition=job["repetition"], goal=goal, tol=spec.controller.tol)
        except Exception as exc:  # noqa: BLE001 - any failure of the viewer's writer
            message = f"{message}; no recording: {type(exc).__name__}: {exc}"
            shown = None
    record = {
        "run_key": key, "experiment": spec.experiment, "variant": job["variant"], "spec_hash": job["spec_hash"],
        "seed": spec.seed,
        "grid_index": job["grid_index"], "repetition": job["repetition"], "params": job["params"],
        "values": resolved_values(spec), "controller": spec.controller.kind, "goal": spec.goal.kind,
        "n_agents": spec.swarm.n, "dim": spec.swarm.dim,
        "status": status, "message": message,
        "steps": result.steps if result is not None else 0,
        "total_time": result.total_time if result is not None else None,
        "initial_objective": result.initial_objective if result is not None else None,
        "final_objective": result.final_objective if result is not None else None,
        "wall_seconds": outcome.wall_seconds, "started_at": outcome.started_at.isoformat(),
        "error": error, "metrics": dict(result.metrics) if result is not None else {},
        "recorded": bool(shown is not None and written),
        "trajectory_every": _every(spec) if written else None,
        "recording_agents": (spec.swarm.n if shown.agents is None else len(shown.agents))
        if shown is not None and written else None,
        "engine": engine, "batch_size": batch_size,
    }
    store.write_record(key, record)
    return record


def _every(spec: ExperimentSpec) -> int | None:
    return spec.record.stride(spec.swarm.n, spec.controller.max_steps) if spec.record.trajectories else None


def run_batch(jobs: list[dict], on_step: Callable[[int, float], None] | None = None) -> list[dict]:
    """Run tasks of one spec together (one task: alone) and write each run's outputs; their records.
    Any process. A failed run is data: its record says ``failed``, with the traceback."""
    store = ResultsDir(jobs[0]["out"])
    specs = [ExperimentSpec.model_validate(job["spec"]) for job in jobs]
    started_at = datetime.now(UTC)
    recorders = [run_recorders(spec, store, job["key"], bool(job["record"]))
                 for spec, job in zip(specs, jobs, strict=True)]
    engine = "single" if len(jobs) == 1 else "batched"
    start = time.perf_counter()
    try:
        problems = [build(spec, (job["grid_index"], job["repetition"])) for spec, job in zip(specs, jobs, strict=True)]
        engine = "shared" if len(jobs) > 1 and identical_inputs(problems) else engine
        problems[0].controller.warm_up()
        start = time.perf_counter()  # the simulation only: not the build, not a first import
        results = simulate_runs(problems, on_step, [[r for r in pair if r is not None] for pair in recorders])
        seconds = (time.perf_counter() - start) / len(jobs)
        outcomes = [RunOutcome(result, result.status, result.message, seconds, started_at) for result in results]
    except NotBatchable:  # not one batch after all: each run alone
        for _, writer in recorders:
            if writer is not None:
                writer.abort()
        return [record for job in jobs for record in run_batch([job], on_step)]
    except Exception as exc:  # noqa: BLE001 - a failed run is data: each run of the batch is recorded failed
        seconds = (time.perf_counter() - start) / len(jobs)
        outcomes = [RunOutcome(None, FAILED, f"{type(exc).__name__}: {exc}", seconds, started_at,
                               traceback.format_exc())] * len(jobs)
    return [finish(store, job, spec, outcome, shown, writer, engine, len(jobs))
            for spec, job, outcome, (shown, writer) in zip(specs, jobs, outcomes, recorders, strict=True)]
