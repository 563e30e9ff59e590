"""Running a plan: every run of a spec's grid, resumable, on any executor.

:func:`run_plan` takes the directory's lock, refuses a directory that holds another
experiment, skips the runs that are done, submits the others to an executor
(:mod:`swarmctl.experiment.executors`) and compacts the datasets at the end. A worker executes
``worker.run_group``: a group of runs, their files, and their records (written last, by
``worker.finish``), and it returns the records, small dicts. A run that raises is recorded as ``failed`` and
the others go on. A ``KeyboardInterrupt`` (Ctrl-C; SIGTERM through the CLI) stops the
workers, compacts the runs that finished and raises :class:`Interrupted`; the runs it cut
off are not recorded (docs/signals.md). See :mod:`swarmctl.io.store` for the layout.
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable
from concurrent.futures import CancelledError, Executor, Future
from dataclasses import dataclass, field
from datetime import UTC, datetime
from functools import partial
from pathlib import Path
from typing import Any

from swarmctl.core.errors import SwarmctlError
from swarmctl.io import tables
from swarmctl.io.manifest import HISTORY, append_history, write_manifest
from swarmctl.io.records import output_failure
from swarmctl.io.store import Damaged, Refused, ResultsDir
from swarmctl.io.verify import inspect, refuse_foreign
from swarmctl.sim.stop import FAILED, NUMERICAL_ERROR

from . import plugins
from .batching import batches
from .changes import describe_changes
from .executors import InlineExecutor, stop, worker_count
from .sweep import RunPlan, RunTask, resolved_values
from .worker import run_group


class OutputConflict(SwarmctlError):
    """The output directory holds results of a different experiment."""


class Interrupted(KeyboardInterrupt):
    """A sweep stopped by Ctrl-C or SIGTERM, after compacting the runs that finished.

    ``done`` of ``planned`` runs have a record in the directory (``new`` of them from this
    invocation); the others are not done, and running the same command again computes them.
    """

    def __init__(self, done: int, planned: int, new: int):
        super().__init__(f"interrupted: {done} of {planned} runs done")
        self.done, self.planned, self.new = done, planned, new


def payload(task: RunTask, out_dir: Path, spec_hash: str) -> dict:
    """A task as plain data, to send to a worker process or a Dask worker."""
    return {"out": str(out_dir), "spec_hash": spec_hash, "key": task.key, "variant": task.variant,
            "grid_index": task.grid_index,
            "repetition": task.repetition, "params": task.params, "record": task.record,
            "spec": task.spec.model_dump(mode="json"), "plugins": plugins.used(task.spec)}


def _failure_record(task: RunTask, spec_hash: str, exc: BaseException) -> dict:
    """The record of a task whose worker died or raised outside the run itself."""
    return {
        "run_key": task.key, "experiment": task.spec.experiment, "variant": task.variant, "spec_hash": spec_hash,
        "seed": task.spec.seed,
        "grid_index": task.grid_index, "repetition": task.repetition, "params": task.params,
        "values": resolved_values(task.spec), "controller": task.spec.controller.kind, "goal": task.spec.goal.kind,
        "n_agents": task.spec.swarm.n,
        "dim": task.spec.swarm.dim, "status": FAILED, "message": f"worker: {type(exc).__name__}: {exc}",
        "steps": 0, "total_time": None, "initial_objective": None, "final_objective": None,
        "wall_seconds": 0.0, "started_at": datetime.now(UTC).isoformat(),
        "error": "".join(traceback.format_exception(exc)), "metrics": {}, "recorded": False, "engine": "single",
        "batch_size": 1,
    }


@dataclass
class Summary:
    """What one ``swarmctl run`` did."""

    planned: int
    executed: list[dict] = field(default_factory=list)
    skipped: int = 0
    failed_before: list[dict] = field(default_factory=list)  # failed runs skipped (not --retry-failed)
    faulty_before: list[dict] = field(default_factory=list)  # numerical_error runs skipped (done, but reported)
    recomputed: list[str] = field(default_factory=list)  # damage found and repaired by running again

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.executed if r["status"] == FAILED]


#: What ``swarmctl plan`` says of each run of a plan.
PLAN_STATES = ("done", FAILED, "todo")


def status_of(plan: RunPlan, out_dir: Path) -> dict[str, str]:
    """For ``swarmctl plan``: each run key -> one of PLAN_STATES ('todo' is what ``run`` would run:
    no record, a damaged record or rows, or a failure in writing outputs). Raises ``Damaged``
    for a manifest that is not one."""
    store = ResultsDir(out_dir)
    manifest = store.manifest()
    if manifest is None or manifest.get("spec_hash") != plan.spec.spec_hash():
        return {task.key: "todo" for task in plan.tasks}
    trusted = _trusted(store, manifest, [t.key for t in plan.tasks])[0]
    return {task.key: "todo" if (record := trusted.get(task.key)) is None or output_failure(record)
            else FAILED if record["status"] == FAILED else "done" for task in plan.tasks}


def _trusted(store: ResultsDir, manifest: dict | None, keys: list[str]) -> tuple[dict[str, dict], list[str]]:
    """The records of ``keys`` that can be trusted as done (or failed), and a line per problem found:
    a damaged record, or rows of a done run that are gone or in a damaged dataset file, makes
    that run one to compute again (``swarmctl.io.verify``); the damaged files are not read."""
    records = store.records(keys)
    if manifest is None:
        return records, []
    report = inspect(store, {**manifest, "run_keys": keys})
    store.untrusted = report.untrusted
    for key in report.lost:
        records.pop(key, None)
    repair = {"record": "the run is computed again", "lost": "the run is computed again",
              "dataset": "not read: the datasets are rebuilt", "checksums": "rewritten by this compaction"}
    lines = [f"{p.path}: {p.what}; {repair[p.kind]}" for p in report.of(*repair)]
    return records, list(dict.fromkeys(lines))


def run_plan(plan: RunPlan, out_dir: Path, executor: Executor, *, manifest: dict, force: bool = False,
             retry_failed: bool = False, on_start: Callable[[int, int], None] | None = None,
             on_done: Callable[[dict], None] | None = None,
             on_step: Callable[[int, float], None] | None = None) -> Summary:
    """Execute the runs of ``plan`` that are not done yet, then compact the datasets.

    ``manifest`` is the run-independent part of the manifest (versions, host, source);
    ``on_start(todo, skipped)`` and ``on_done(record)`` report progress; ``on_step`` is
    passed to in-process runs only (a long run's progress bar).
    """
    store = ResultsDir(out_dir)
    with store.lock():
        refuse_foreign(out_dir)
        try:
            existing = store.manifest()
        except Damaged:
            if not force:
                raise
            store.clear()
            existing = None
        legacy = (out_dir / "runs.parquet").exists()
        if (existing is not None and existing.get("spec_hash") != plan.spec.spec_hash()) or legacy:
            if not force:
                found = existing.get("spec_hash") if existing else "an older layout"
                changed = describe_changes(existing.get("spec"), plan.spec.model_dump(mode="json")) \
                    if existing else ""
                raise OutputConflict(
                    f"--out: {out_dir} holds results of another spec (spec hash {found}, this one "
                    f"{plan.spec.spec_hash()}{'; changed: ' + changed if changed else ''}); expected an empty "
                    "directory or one of the same spec, pass --force to replace them or choose another --out")
            store.clear()
            existing = None
        keys = [t.key for t in plan.tasks]
        # Trust before skipping: a run whose record or rows are damaged is not done (run again).
        records, damage = _trusted(store, existing, keys)
        todo = [t for t in plan.tasks if t.key not in records or (records[t.key]["status"] == FAILED and (
            retry_failed or output_failure(records[t.key])))]
        summary = Summary(planned=len(plan.tasks), skipped=len(plan.tasks) - len(todo), recomputed=damage)
        again = {t.key for t in todo}
        skipped = [records[k] for k in keys if k not in again]
        summary.failed_before = [r for r in skipped if r["status"] == FAILED]
        summary.faulty_before = [r for r in skipped if r["status"] == NUMERICAL_ERROR]
        started_at = datetime.now(UTC)
        # The first invocation's provenance stays; a no-op rerun leaves manifest.json as it is
        # and only adds its line to the history.
        first = existing
        changes = (first is None or bool(todo) or first.get("run_keys") != keys or first.get("finished_at") is None
                   or store.needs_compaction([k for k in keys if k in records]))
        if changes:
            write_manifest(out_dir / "manifest.json", _manifest(plan, manifest, first, started_at, None))
        if on_start is not None:
            on_start(len(todo), summary.skipped)

        stopping = threading.Event()  # set on an interrupt: from then on nothing is recorded as failed
        lost: list[tuple[list[RunTask], BaseException]] = []  # dead workers' tasks, recorded by this thread
        called = threading.Semaphore(0)  # one release per finished callback: the results are all in

        def report(done: list[dict]) -> None:
            for record in done:
                records[record["run_key"]] = record
                summary.executed.append(record)
                if on_done is not None:
                    on_done(record)

        def record_lost(group: list[RunTask], exc: BaseException) -> None:
            done = [_failure_record(task, spec_hash, exc) for task in group]
            for record in done:
                store.write_record(record["run_key"], record)
            report(done)

        def finished(group: list[RunTask], future: Future) -> None:
            try:
                try:
                    done = future.result()
                except BaseException as exc:  # noqa: BLE001 - a dead worker is a failed run, not a dead sweep
                    if stopping.is_set() or isinstance(exc, (KeyboardInterrupt, CancelledError)):
                        return  # an interrupted run is not done, and not failed: the next run computes it
                    if threading.current_thread() is threading.main_thread():
                        record_lost(group, exc)
                    else:  # the pool's thread: a SIGTERM of the whole process group may be on its way to us
                        lost.append((group, exc))
                    return
                report(done)
            finally:
                called.release()

        spec_hash = plan.spec.spec_hash()
        inline = on_step if isinstance(executor, InlineExecutor) else None
        before = {key: record.get("started_at") for key, record in records.items()}
        futures = []
        try:
            for group in batches(todo, worker_count(executor)):
                jobs = [payload(task, out_dir, spec_hash) for task in group]
                future = executor.submit(run_group, jobs, inline) if inline else executor.submit(run_group, jobs)
                future.add_done_callback(partial(finished, group))
                futures.append(future)
            for _ in futures:  # not wait(futures): a future's waiters wake before its callbacks have run
                called.acquire()
        except KeyboardInterrupt:  # Ctrl-C, or SIGTERM through the CLI: stop, keep what is done, say so
            stopping.set()
            stop(executor)  # queued runs cancelled, running ones abandoned; no worker writes after this
            written = store.records(keys)  # what the workers finished, whether or not we heard of it
            _compact(store, keys, written, plan.axes, any(t.spec.record.trajectories for t in plan.tasks))
            append_history(out_dir / HISTORY, _invocation(manifest, summary, started_at, None))
            raise Interrupted(len(written), len(keys),
                              sum(1 for k, r in written.items() if before.get(k, 0) != r.get("started_at"))) from None
        for group, exc in lost:
            record_lost(group, exc)
        done = [k for k in keys if k in records]
        if todo or store.needs_compaction(done):
            _compact(store, keys, records, plan.axes, any(t.spec.record.trajectories for t in plan.tasks))
        finished_at = datetime.now(UTC)
        if changes:
            write_manifest(out_dir / "manifest.json", _manifest(plan, manifest, first, started_at, finished_at))
        append_history(out_dir / HISTORY, _invocation(manifest, summary, started_at, finished_at))
    return summary


def _invocation(base: dict, summary: Summary, started_at: datetime, finished_at: datetime | None) -> dict:
    """One line of history.jsonl: how it was asked, where, and what it did (``finished_at`` None
    when it was interrupted)."""
    return {**base, "started_at": started_at.isoformat(), "interrupted": finished_at is None,
            "finished_at": finished_at.isoformat() if finished_at else None, "planned": summary.planned,
            "executed": len(summary.executed), "failed": len(summary.failed), "skipped": summary.skipped,
            "run_keys_executed": [r["run_key"] for r in summary.executed]}


def _compact(store: ResultsDir, keys: list[str], records: dict[str, dict], axes: dict[str, list],
             trajectories: bool) -> list[str]:
    """Rebuild the datasets from the run records of ``keys`` that exist; the keys compacted."""
    done = [k for k in keys if k in records]
    store.compact(done, tables.runs_table([records[k] for k in done], axes), trajectories=trajectories)
    return done


def compact_results(out_dir: Path) -> tuple[int, int]:
    """Rebuild the datasets of a results directory from its run records (after a crash);
    ``(runs compacted, runs planned)``. Raises ``Refused`` (no manifest, another process
    holds the directory, a foreign file in a dataset folder) or ``Damaged`` (a record,
    a dataset or a manifest that is not what swarmctl wrote, or rows of runs that are gone:
    ``swarmctl run`` computes those again)."""
    store = ResultsDir(out_dir)
    manifest = store.manifest() if out_dir.is_dir() else None
    if manifest is None:
        raise Refused(f"RESULTS_DIR: expected a results directory with manifest.json, got {out_dir}")
    plugins.declare_recorded(manifest)  # the columns of their metrics
    with store.lock():
        refuse_foreign(out_dir)
        keys = manifest["run_keys"]
        report = inspect(store, manifest)
        if report.lost:
            raise Damaged(list(dict.fromkeys(p.line() for p in report.of("record", "dataset", "lost"))))
        store.untrusted = report.untrusted
        trajectories = (out_dir / "trajectories" / "part-00000.parquet").exists() or any(
            out_dir.glob("parts/*/trajectories.parquet"))
        done = _compact(store, keys, report.records, manifest["grid"]["axes"], trajectories)
    return len(done), len(keys)


def _manifest(plan: RunPlan, base: dict, first: dict | None, started_at: datetime,
              finished_at: datetime | None) -> dict[str, Any]:
    """The manifest: the plan (resolved spec, grid, every run), and the provenance of the
    invocation that first wrote this directory (``first``, the existing manifest of the
    same spec, else this one: ``base`` and ``started_at``). ``finished_at`` is when the last
    invocation that ran or compacted anything ended (null while one is running); each
    invocation is in ``history.jsonl``."""
    if first is not None:
        document = {k: first[k] for k in base if k in first}
        created = first.get("started_at", started_at.isoformat())
    else:
        document = dict(base)
        created = started_at.isoformat()
    document.update({
        "experiment": plan.spec.experiment,
        "spec_hash": plan.spec.spec_hash(),
        "spec": plan.spec.model_dump(mode="json"),
        "grid": {"axes": plan.axes, "points": plan.grid_points, "repetitions": plan.spec.repetitions,
                 "variants": list(plan.spec.variants) or None},
        "run_keys": [t.key for t in plan.tasks],
        "plugins": list({p["module"]: p for t in plan.tasks for p in plugins.used(t.spec)}.values()),
        "plan": [{"run_key": t.key, "variant": t.variant, "grid_index": t.grid_index, "repetition": t.repetition,
                  "params": t.params} for t in plan.tasks],
        "notes": list(plan.notes),
        "history": HISTORY,
        "started_at": created,
        "finished_at": finished_at.isoformat() if finished_at else None,
    })
    return document
