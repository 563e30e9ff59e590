"""Running a plan: every run of a spec's grid, resumable, on any executor.

:func:`run_plan` takes the directory's lock, refuses a directory that holds another experiment,
skips the runs that are done, submits the others to an executor
(:mod:`swarmctl.experiment.executors`) in batches (:mod:`swarmctl.experiment.batching`) and
compacts the datasets at the end. A worker executes ``worker.run_batch``: it computes a batch,
writes its rows as one part per dataset and commits its records together, last
(docs/results-layout.md), and returns them. A run that raises is recorded as ``failed`` and the
others go on. A ``KeyboardInterrupt`` (Ctrl-C; SIGTERM through the CLI) stops the workers,
compacts the batches that finished and raises :class:`Interrupted`; the batches it cut off are
not recorded (docs/signals.md).
"""

from __future__ import annotations

import json
import signal
import threading
from collections.abc import Callable
from concurrent.futures import CancelledError, Executor, Future
from dataclasses import dataclass, field
from datetime import UTC, datetime
from functools import partial
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from swarmctl.core.errors import SwarmctlError
from swarmctl.io import tables
from swarmctl.io.atomic import write_with
from swarmctl.io.checksums import sha256_of
from swarmctl.io.disk import full, is_full
from swarmctl.io.manifest import HISTORY, append_history, write_manifest
from swarmctl.io.records import RunRecord
from swarmctl.io.store import FORMAT, PLAN, Committed, Damaged, Refused, ResultsDir, keys_digest
from swarmctl.io.verify import inspect, refuse_foreign
from swarmctl.sim.stop import FAILED, NUMERICAL_ERROR

from . import plugins
from .batching import Batcher
from .changes import describe_changes
from .executors import InlineExecutor, stop, worker_count
from .sweep import RunPlan
from .worker import Batch, failure, run_batch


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


@dataclass
class Summary:
    """What one ``swarmctl run`` did."""

    planned: int
    executed: list[RunRecord] = field(default_factory=list)
    skipped: int = 0
    failed_before: list[RunRecord] = field(default_factory=list)  # failed runs skipped (not --retry-failed)
    faulty_before: list[RunRecord] = field(default_factory=list)  # numerical_error runs skipped (done, reported)
    recomputed: list[str] = field(default_factory=list)  # damage found and repaired by running again

    @property
    def failed(self) -> list[RunRecord]:
        return [r for r in self.executed if r.status == FAILED]


#: What ``swarmctl plan`` says of each run of a plan.
PLAN_STATES = ("done", FAILED, "todo")


def status_of(plan: RunPlan, out_dir: Path) -> list[str]:
    """For ``swarmctl plan``: each run's state in plan order, one of PLAN_STATES ('todo' is what
    ``run`` would run: no record, a damaged record or rows, or a failure in writing outputs).
    Raises ``Damaged`` for a manifest that is not one."""
    store = ResultsDir(out_dir)
    manifest = store.manifest()
    if manifest is None or manifest.get("spec_hash") != plan.spec.spec_hash():
        return ["todo"] * len(plan.keys)
    records = _trusted(store, manifest, plan.keys)[0].records
    return ["todo" if (record := records.get(key)) is None or record.output_failure
            else FAILED if record.status == FAILED else "done" for key in plan.keys]


def _trusted(store: ResultsDir, manifest: dict | None, keys: list[str]) -> tuple[Committed, list[str]]:
    """The committed records, keeping those of ``keys`` that can be trusted as done (or failed), and
    a line per problem found: a damaged record, or rows of a done run that are gone or in a damaged
    dataset file, makes that run one to compute again (``swarmctl.io.verify``); the damaged files
    are not read."""
    if manifest is None:
        return store.committed(), []
    report = inspect(store, manifest, keys)
    for key in report.lost:
        report.committed.records.pop(key, None)
    lines = [f"{p.path}: {p.what}; {p.repair}" for p in report.problems if p.repair]
    return report.committed, list(dict.fromkeys(lines))


def _open(store: ResultsDir, plan: RunPlan, force: bool) -> dict | None:
    """The directory's manifest for this plan (None: a new directory), after refusing one that holds
    something else: foreign files, a damaged manifest, another spec, an older layout (all but the
    foreign files are replaced with ``force``)."""
    refuse_foreign(store.path)
    if ((store.path / "manifest.json").exists() or (store.path / HISTORY).exists()) and not store.made_by_swarmctl():
        raise Refused(f"--out: {store.path} holds a manifest.json or history.jsonl that swarmctl did not write; "
                      "expected an empty directory or a results directory swarmctl made (--force clears only "
                      "those): choose another --out")
    try:
        existing = store.manifest()
    except Damaged:
        if not force:
            raise
        store.clear()
        existing = None
    legacy = store.legacy()
    if (existing is not None and existing.get("spec_hash") != plan.spec.spec_hash()) or legacy:
        if not force:
            found = existing.get("spec_hash") if existing else "an older layout"
            changed = describe_changes(existing.get("spec"), plan.spec.model_dump(mode="json")) if existing else ""
            raise OutputConflict(
                f"--out: {store.path} holds results of another spec (spec hash {found}, this one "
                f"{plan.spec.spec_hash()}{'; changed: ' + changed if changed else ''}); expected an empty "
                "directory or one of the same spec, pass --force to replace them or choose another --out")
        store.clear()
        existing = None
    return existing


class _Collector:
    """The records of the batches as they finish (any thread), and the batches whose worker died."""

    def __init__(self, store: ResultsDir, committed: Committed, summary: Summary,
                 on_done: Callable[[RunRecord], None] | None, on_computed: Callable[[RunRecord], None] | None):
        self.store, self.committed, self.summary, self.on_done = store, committed, summary, on_done
        self.on_computed = on_computed
        self.inline = False  # inline batches report their runs group by group (computed), before committing
        self.stopping = threading.Event()  # set on an interrupt: from then on nothing is recorded as failed
        self.lost: list[tuple[Batch, BaseException]] = []  # dead workers' batches, recorded by the main thread
        self.called = threading.Semaphore(0)  # one release per finished callback: the results are all in
        self.batcher: Batcher | None = None  # learns the seconds per run from every batch reported
        self.fatal: BaseException | None = None  # a full disk, or an error in a callback: the sweep stops with it

    def computed(self, done: list[RunRecord]) -> None:
        if self.on_computed is not None:
            for record in done:
                self.on_computed(record)

    def report(self, batch: Batch, done: list[RunRecord]) -> None:
        if self.batcher is not None:
            self.batcher.learn(done)
        if not self.inline:
            self.computed(done)
        for record in done:
            self.committed.records[record.run_key] = record
            self.committed.batch_of[record.run_key] = batch.id
            self.summary.executed.append(record)
            if self.on_done is not None:
                self.on_done(record)

    def record_lost(self, batch: Batch, exc: BaseException) -> None:
        done = [failure(task, batch.spec_hash, exc) for task in batch.tasks]
        self.store.commit(batch.id, done)
        self.report(batch, done)

    def finished(self, batch: Batch, future: Future) -> None:
        try:
            try:
                done = future.result()
            except BaseException as exc:  # noqa: BLE001 - a dead worker is a failed run, not a dead sweep
                if self.stopping.is_set() or isinstance(exc, (KeyboardInterrupt, CancelledError)):
                    return  # an interrupted run is not done, and not failed: the next run computes it
                if is_full(exc):  # the batch could not be committed: not done, and not failed by its inputs
                    self.fatal = self.fatal or full(Path(batch.out) / "parts" / batch.id, exc)
                elif threading.current_thread() is threading.main_thread():
                    self.record_lost(batch, exc)
                else:  # the pool's thread: a SIGTERM of the whole process group may be on its way to us
                    self.lost.append((batch, exc))
                return
            self.report(batch, done)
        except Exception as exc:  # noqa: BLE001 - raised in a callback it would only be logged: the main thread raises it
            self.fatal = self.fatal or (full(Path(batch.out) / "parts" / batch.id, exc) if is_full(exc) else exc)
        finally:
            self.called.release()


def run_plan(plan: RunPlan, out_dir: Path, executor: Executor, *, manifest: dict, force: bool = False,
             retry_failed: bool = False, on_start: Callable[[int, int], None] | None = None,
             on_done: Callable[[RunRecord], None] | None = None,
             on_computed: Callable[[RunRecord], None] | None = None,
             on_step: Callable[[int, float], None] | None = None) -> Summary:
    """Execute the runs of ``plan`` that are not done yet, then compact the datasets.

    ``manifest`` is the run-independent part of the manifest (versions, host, source);
    ``on_start(todo, skipped)`` and ``on_done(record)`` (its batch committed) report progress,
    and ``on_computed(record)`` as soon as a run is known (inline: group by group, before its
    batch is committed); ``on_step`` is passed to in-process runs only (a long run's progress bar).
    """
    store = ResultsDir(out_dir)
    with store.lock():
        existing = _open(store, plan, force)
        keys = plan.keys
        # Trust before skipping: a run whose record or rows are damaged is not done (run again).
        committed, damage = _trusted(store, existing, keys)
        records = committed.records
        todo = [t for t in plan.tasks if t.key not in records or (records[t.key].status == FAILED and (
            retry_failed or records[t.key].output_failure))]
        summary = Summary(planned=len(keys), skipped=len(keys) - len(todo), recomputed=damage)
        again = {t.key for t in todo}
        skipped = [records[k] for k in keys if k not in again]
        summary.failed_before = [r for r in skipped if r.status == FAILED]
        summary.faulty_before = [r for r in skipped if r.status == NUMERICAL_ERROR]
        started_at = datetime.now(UTC)
        # The first invocation's provenance stays; a no-op rerun leaves manifest.json as it is
        # and only adds its line to the history.
        changes = (existing is None or bool(todo) or existing["plan"].get("sha256_keys") != plan_digest(plan)
                   or existing.get("finished_at") is None
                   or store.needs_compaction([k for k in keys if k in records], committed))
        collector = _Collector(store, committed, summary, on_done, on_computed)
        before = {key: record.started_at for key, record in records.items()}
        finished_at: datetime | None = None
        ended: BaseException | None = None
        try:  # from the first write into the directory on, the invocation gets its history line
            try:
                if changes:
                    _write_manifest(store, plan, manifest, existing, started_at, None)
                if on_start is not None:
                    on_start(len(todo), summary.skipped)
                _execute(plan, todo, store, executor, collector, on_step)
                for batch, exc in collector.lost:
                    collector.record_lost(batch, exc)
                if todo or store.needs_compaction([k for k in keys if k in records], committed):
                    _compact(store, keys, committed, plan)
                if changes:
                    _write_manifest(store, plan, manifest, existing, started_at, datetime.now(UTC))
                finished_at = datetime.now(UTC)
            except KeyboardInterrupt:  # Ctrl-C, or SIGTERM through the CLI, also in the last compaction: stop,
                collector.stopping.set()  # keep what is done, say so
                stop(executor)  # queued batches cancelled, running ones abandoned; no worker writes after this
                written = store.committed()  # what the workers finished, whether or not we heard of it
                done = [k for k in keys if k in written.records]
                _compact(store, keys, written, plan)  # a second interrupt stops this: `swarmctl compact` ends it
                raise Interrupted(len(done), len(keys),
                                  sum(1 for k in done if before.get(k) != written.records[k].started_at)) from None
        except BaseException as exc:
            ended = exc
            raise
        finally:  # every invocation gets its line: interrupted (once or twice), failed on a full disk, or done
            _record_invocation(out_dir / HISTORY, _invocation(manifest, summary, started_at, finished_at, ended),
                               failing=ended is not None)
    return summary


def _record_invocation(path: Path, entry: dict, failing: bool) -> None:
    """Append the invocation's line with Ctrl-C and SIGTERM held back until it is written (a signal
    then arrives after it). When the command is already failing (a full disk), a line that cannot
    be written either is given up: the first error is the one to report."""
    held = {signal.SIGINT, signal.SIGTERM}
    main = threading.current_thread() is threading.main_thread()
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held) if main else None
    try:
        append_history(path, entry)
    except (OSError, SwarmctlError) as exc:
        if not failing:
            if is_full(exc):
                raise full(path, exc) from None
            raise
    finally:
        if previous is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _execute(plan: RunPlan, todo: list, store: ResultsDir, executor: Executor, collector: _Collector,
             on_step: Callable[[int, float], None] | None) -> None:
    """Cut ``todo`` into batches as the sweep goes (``batching.Batcher``), keep two per worker in
    flight, and return when every one has been collected."""
    spec_hash = plan.spec.spec_hash()
    inline = collector.inline = isinstance(executor, InlineExecutor)
    workers = worker_count(executor)
    batcher = collector.batcher = Batcher(todo, workers)

    def submit() -> bool:
        while tasks := batcher.next():
            specs = {id(task.spec): task.spec for task in tasks}.values()  # a cell's runs share one spec
            used = tuple({p["module"]: p for spec in specs for p in plugins.used(spec)}.values())
            batch = Batch(str(store.path), spec_hash, tuple(tasks), used)
            try:
                future = executor.submit(run_batch, batch, collector.computed, on_step) if inline else \
                    executor.submit(run_batch, batch)
            except Exception as exc:  # noqa: BLE001 - a broken pool takes no more work: its batches fail
                collector.record_lost(batch, exc)
                continue
            future.add_done_callback(partial(collector.finished, batch))
            return True
        return False

    in_flight = sum(submit() for _ in range(2 * workers))
    while in_flight:  # not wait(futures): a future's waiters wake before its callbacks have run
        collector.called.acquire()
        if collector.fatal is not None:  # a full disk: no batch can be committed; stop the others
            collector.stopping.set()
            stop(executor)
            raise collector.fatal
        in_flight += submit() - 1


def _invocation(base: dict, summary: Summary, started_at: datetime, finished_at: datetime | None,
                ended: BaseException | None = None) -> dict:
    """One line of history.jsonl: how it was asked, where, and what it did (``finished_at`` None
    when it was interrupted or stopped by an error, ``error`` saying which error)."""
    interrupted = isinstance(ended, KeyboardInterrupt)
    error = None if ended is None or interrupted else " ".join(str(ended).split())[:300] or type(ended).__name__
    return {**base, "started_at": started_at.isoformat(), "interrupted": interrupted, "error": error,
            "finished_at": finished_at.isoformat() if finished_at else None, "planned": summary.planned,
            "executed": len(summary.executed), "failed": len(summary.failed), "skipped": summary.skipped,
            "run_keys_executed": [r.run_key for r in summary.executed]}


def _compact(store: ResultsDir, keys: list[str], committed: Committed, plan: RunPlan | None = None,
             axes: dict[str, list] | None = None, trajectories: bool | None = None) -> list[str]:
    """Rebuild the datasets from the committed records of ``keys``; the keys compacted."""
    done = [k for k in keys if k in committed.records]
    if plan is not None:
        axes, trajectories = plan.axes, any(t.spec.record.trajectories for t in plan.cells)
    store.compact(done, tables.runs_table([committed.records[k] for k in done], axes), bool(trajectories), committed)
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
        keys = store.plan_keys(manifest)
        report = inspect(store, manifest, keys)
        if report.blocking:
            raise Damaged(report.blocking)
        trajectories = (out_dir / "trajectories" / "part-00000.parquet").exists() or any(
            out_dir.glob("parts/*/trajectories.parquet"))
        done = _compact(store, keys, report.committed, axes=manifest["grid"]["axes"], trajectories=trajectories)
    return len(done), len(keys)


def plan_table(plan: RunPlan) -> pa.Table:
    """The plan's runs in order, as ``plan.parquet`` holds them (swept values as JSON text)."""
    return pa.table({
        "run_key": pa.array(plan.keys, pa.string()),
        "variant": pa.array([t.variant for t in plan.tasks], pa.string()),
        "grid_index": pa.array([t.grid_index for t in plan.tasks], pa.int64()),
        "repetition": pa.array([t.repetition for t in plan.tasks], pa.int64()),
        "params": pa.array([json.dumps(t.params, sort_keys=True) for t in plan.tasks], pa.string()),
    })


def plan_digest(plan: RunPlan) -> str:
    """What identifies a plan's runs (their keys, in order), to tell whether the plan changed."""
    return keys_digest(plan.keys)


def _write_manifest(store: ResultsDir, plan: RunPlan, base: dict, first: dict | None, started_at: datetime,
                    finished_at: datetime | None) -> None:
    """The plan file and the manifest: the plan (resolved spec, grid, the runs in ``plan.parquet``),
    and the provenance of the invocation that first wrote this directory (``first``, the existing
    manifest of the same spec, else this one: ``base`` and ``started_at``). ``finished_at`` is when
    the last invocation that ran or compacted anything ended (null while one is running); each
    invocation is in ``history.jsonl``."""
    path = store.path / PLAN
    digest = plan_digest(plan)
    if first is None or first.get("plan", {}).get("sha256_keys") != digest or not path.is_file():
        table = plan_table(plan)
        write_with(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"))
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
        "seeding": plan.spec.seeding.model_dump(),  # also when it is the default, absent from the spec
        "grid": {"axes": plan.axes, "points": plan.grid_points, "repetitions": plan.spec.repetitions,
                 "variants": plan.variants or None},
        "format": FORMAT,
        "plan": {"file": PLAN, "runs": len(plan.keys), "sha256": sha256_of(path), "sha256_keys": digest},
        "plugins": list({p["module"]: p for t in plan.cells for p in plugins.used(t.spec)}.values()),
        "notes": list(plan.notes),
        "history": HISTORY,
        "started_at": created,
        "finished_at": finished_at.isoformat() if finished_at else None,
    })
    write_manifest(store.path / "manifest.json", document)

