"""Monte Carlo repetitions advanced together (``swarmctl.sim.batch``), chosen by the runner.

The repetitions of one grid point and variant share their spec and differ only in their
seeded streams; where the controller and noise support it (exact greedy, random
rotations; thrust and position noise) they run as one batch ``(B, n, d)``, which gives
each run exactly the numbers the one-run engine gives (``docs/batching.md``). The runner
groups them here: :func:`batches` splits a plan's tasks into groups (at most one per
worker, and small enough to keep every step of every run in memory), and
:func:`run_batch` is what a worker executes for a group. A group of one, or one that
cannot be batched, runs through the one-run engine, task by task.
"""

from __future__ import annotations

import time
from dataclasses import replace
from datetime import datetime, timezone
from typing import Callable, Sequence

from swarmctl.core.errors import SwarmctlError
from swarmctl.io.store import ResultsDir

from .build import RunOutcome, build
from .spec import ExperimentSpec
from .sweep import RunTask

#: A batch keeps every step of every run until it ends (the runs' frames): at most this many
#: agent-steps in one batch (``B x (max_steps + 1) x n``, about 50 bytes each).
BATCH_AGENT_STEPS = 20_000_000


def batches(tasks: Sequence[RunTask], workers: int = 1) -> list[list[RunTask]]:
    """The tasks in groups that one worker runs together, in plan order of their first task.

    Tasks of the same variant and grid point form a group (their specs are equal), split
    into ``workers`` parts so that every worker gets a share, and further so that a part
    holds at most :data:`BATCH_AGENT_STEPS`. Groups of one run alone.
    """
    groups: dict[tuple, list[RunTask]] = {}
    for task in tasks:
        groups.setdefault((task.variant, task.grid_index), []).append(task)
    out: list[list[RunTask]] = []
    for group in groups.values():
        spec = group[0].spec
        per_run = (spec.controller.max_steps + 1) * spec.swarm.n
        parts = max(workers, 1, -(-len(group) * per_run // BATCH_AGENT_STEPS))
        size = -(-len(group) // min(parts, len(group)))  # parts of equal size
        out.extend(group[i:i + size] for i in range(0, len(group), size))
    return out


def run_batch(jobs: list[dict], on_step: Callable[[int, float], None] | None = None) -> list[dict]:
    """Run tasks of one spec together and write each run's outputs; their records. Any process."""
    from swarmctl.sim.batch import identical_inputs, simulate_batch, supports_batch

    from .campaign import finish, run_recorders, run_task

    if len(jobs) == 1:
        return [run_task(jobs[0], on_step)]
    store = ResultsDir(jobs[0]["out"])
    specs = [ExperimentSpec.model_validate(job["spec"]) for job in jobs]
    started_at = datetime.now(timezone.utc)
    try:
        problems = [build(spec, (job["grid_index"], job["repetition"])) for spec, job in zip(specs, jobs)]
        first = problems[0]
        if not supports_batch(first.controller, first.disturbances):
            raise _NotBatched
        shared = identical_inputs(problems)
        first.controller.warm_up()
        start = time.perf_counter()
        results = simulate_batch(problems, on_step)
        seconds = (time.perf_counter() - start) / len(jobs)
    except Exception:  # noqa: BLE001 - not batchable, or one run is bad: the one-run engine says which
        return [run_task(job, on_step) for job in jobs]
    engine = "shared" if shared else "batched"
    records = []
    for spec, job, result in zip(specs, jobs, results):
        shown, writer = run_recorders(spec, store, job["key"], bool(job["record"]))
        _replay(result, [r for r in (shown, writer) if r is not None])
        if shown is not None:  # the recording shows what its recorder kept, as after a single run
            result = replace(result, frames=shown.frames())
        outcome = RunOutcome(result, result.status, result.message, seconds, started_at)
        records.append(finish(store, job, spec, outcome, shown, writer, engine, len(jobs)))
    return records


class _NotBatched(SwarmctlError):
    """The controller or the noise has no batched form."""


def _replay(result, recorders: Sequence) -> None:
    """Hand a batched run's frames (every step, every agent) to its recorders, as the loop would have."""
    positions, thrust = result.frames.positions, result.frames.world_thrust
    last = result.steps
    for recorder in recorders:
        for step in range(last + 1):
            if recorder.wants(step) or step == last:
                agents = recorder.agents
                recorder.emit(step, positions[step] if agents is None else positions[step][agents],
                              thrust[step] if agents is None else thrust[step][agents])
