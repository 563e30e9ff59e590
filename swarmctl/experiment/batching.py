"""Monte Carlo repetitions advanced together (``swarmctl.sim.loop.simulate_runs``), chosen by the runner.

The repetitions of one grid point and variant share their spec and differ only in their
seeded streams, so they run as one batch ``(B, n, d)``, whatever the controller, which gives
each run exactly the numbers it gives alone (``docs/batching.md``). The runner groups them
here: :func:`batches` splits a plan's tasks into groups (at most one per worker, and small
enough for the frames their recorders hold at once), and :func:`run_batch` is what a worker
executes for a group, of one run or more. Runs that are not one batch (``NotBatchable``) run
one by one; any other failure of a batch fails its runs, each with the traceback.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Sequence
from datetime import UTC, datetime

from swarmctl.io.store import ResultsDir
from swarmctl.sim.loop import simulate_runs
from swarmctl.sim.runs import NotBatchable, identical_inputs
from swarmctl.sim.stop import FAILED

from .build import RunOutcome, build
from .spec import ExperimentSpec
from .sweep import RunTask

#: The runs of a batch stream their frames side by side, each recorder holding up to a chunk of
#: rows: at most this many agent-steps in one batch (``B x (max_steps + 1) x n``, about 50 bytes each).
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
    """Run tasks of one spec together (one task: alone) and write each run's outputs; their records.
    Any process. A failed run is data: its record says ``failed``, with the traceback."""
    from .campaign import finish, run_recorders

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
