"""A results directory that survives crashes, resumes, and is read as one dataset.

Its layout, which names are swarmctl's (``clear`` removes those and nothing else) and how
compaction replaces a dataset are docs/results-layout.md. Every file is written under a dot-name
and renamed into place (``swarmctl.io.atomic``), so ``kill -9`` at any moment leaves only complete
runs and stray temporaries, which the next run removes (only the names it writes, where it writes
them: ``_TEMPORARIES``). A batch of runs is written as one: ``parts/<batch>/`` holds one Parquet part
per dataset and, written last, ``records.jsonl``, one :class:`~swarmctl.io.records.RunRecord` per line:
a run is done when a committed record says so.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import re
from collections import Counter
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from swarmctl.core.errors import SwarmctlError
from swarmctl.io import places
from swarmctl.io.atomic import atomic_path, write_bytes, write_with
from swarmctl.io.checksums import NAME as CHECKSUMS
from swarmctl.io.checksums import Checksums, ChecksumsError, entry_of, sha256_of
from swarmctl.io.disk import full, is_full
from swarmctl.io.lock import Refused, exclusive, holder
from swarmctl.io.records import KEY, RunRecord, manifest_problem, parse_record
from swarmctl.io.rows import copy_runs, key_counts
from swarmctl.io.tables import AGENTS_SCHEMA, GOALS_SCHEMA, STEPS_SCHEMA, TRAJECTORIES_SCHEMA, parquet_options
from swarmctl.sim.stop import FAILED

PART = "part-00000.parquet"
TABLES = ("steps", "trajectories", "goals", "agents")
SCHEMAS = {"steps": STEPS_SCHEMA, "trajectories": TRAJECTORIES_SCHEMA, "goals": GOALS_SCHEMA, "agents": AGENTS_SCHEMA}
DATASETS = ("runs", *TABLES)
#: A batch's records, committed last (``parts/<batch>/records.jsonl``).
RECORDS = "records.jsonl"
#: The files of ``parts/<batch>/`` (and the legacy top-level files of the layout before datasets).
PART_FILES = (RECORDS, "steps.parquet", "goals.parquet", "trajectories.parquet", "agents.parquet")
LEGACY = ("runs.parquet", "steps.parquet", "trajectories.parquet")
#: The plan's runs in order (run key, variant, grid point, repetition, swept values), beside the manifest.
PLAN = "plan.parquet"
#: The manifest's ``format``: the directory is one that swarmctl made (``--force`` clears no other).
FORMAT = "swarmctl results"


#: Called before every record is written, in the writing process; a pool worker installs one
#: that ends it when the sweep that started it is gone (``swarmctl.experiment.executors``).
RECORD_GUARDS: list[Callable[[], None]] = []


class Damaged(SwarmctlError):
    """Files of the directory are not what swarmctl wrote (``lines``: one per problem, path and what to do)."""

    code = 1


#: The temporaries this program writes (``.NAME.tmp-PID`` beside NAME, ``swarmctl.io.atomic``),
#: by folder below the results directory: only these are removed after a crash.
_TEMPORARIES = {
    ".": re.compile(r"\.(manifest\.json|checksums\.json|plan\.parquet)\.tmp-\d+"),
    "dataset": re.compile(r"\.part-00000\.parquet\.tmp-\d+"),
    "parts": re.compile(r"\.(records\.jsonl|(steps|goals|trajectories|agents)\.parquet)\.tmp-\d+"),
    "recordings": re.compile(r"\.[0-9a-f]{16}\.rrd\.tmp-\d+"),
}


@dataclass
class Committed:
    """The committed records of a directory: the record that counts for each run (the latest, when a
    run was computed again), the batch that holds it, and a line per damaged records file or line."""

    records: dict[str, RunRecord] = field(default_factory=dict)
    batch_of: dict[str, str] = field(default_factory=dict)
    problems: list[tuple[Path, str]] = field(default_factory=list)
    #: Beside each problem: its file, the line's number (0: the whole file) and the run key it names (or None).
    damaged: list[tuple[Path, int, str | None]] = field(default_factory=list)
    untrusted: set[str] = field(default_factory=set)  # datasets whose file a check found damaged: never read


def keys_digest(keys: list[str]) -> str:
    """What identifies a plan's runs (their keys, in order): the manifest's ``plan.sha256_keys``."""
    return "keys:" + hashlib.sha256("\n".join(keys).encode()).hexdigest()


def _named_key(line: bytes) -> str | None:
    """The run key a damaged record line still names, if any (its run is then known to be damaged)."""
    try:
        key = json.loads(line).get("run_key")
    except (ValueError, AttributeError):
        return None
    return key if isinstance(key, str) and KEY.fullmatch(key) else None


class ResultsDir:
    """One experiment's results directory."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.parts = self.path / "parts"
        self.recordings = self.path / "recordings"

    # --- exclusive use ----------------------------------------------------------

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the directory exclusively (``swarmctl.io.lock``), after refusing a directory whose own
        places are links or of another kind (``swarmctl.io.places``); then clear what a killed run left."""
        with exclusive(self.path):
            places.refuse(self.path)
            self._remove_temporaries()
            self.remove_stray_parts()
            yield

    def holder(self) -> str | None:
        """Who holds the directory's lock now (None when nobody does)."""
        return holder(self.path)

    def _remove_temporaries(self) -> None:
        """Temporaries of a process that was killed mid-write: only the names this program
        writes, where it writes them (``_TEMPORARIES``); a user's own dot-files stay."""
        folders = [(self.path, _TEMPORARIES["."]), (self.recordings, _TEMPORARIES["recordings"])]
        folders += [(self.path / name, _TEMPORARIES["dataset"]) for name in ("runs", *TABLES)]
        if self.parts.is_dir():
            folders += [(part, _TEMPORARIES["parts"]) for part in self.parts.iterdir() if part.is_dir()]
        for folder, pattern in folders:
            if not folder.is_dir():
                continue
            for tmp in folder.iterdir():
                if pattern.fullmatch(tmp.name) and not tmp.is_symlink():
                    with contextlib.suppress(FileNotFoundError):
                        tmp.unlink()

    # --- what is done -----------------------------------------------------------

    def manifest(self) -> dict | None:
        """The plan of the directory; None when it has no manifest.json. Raises :class:`Damaged`
        when there is one that is not a manifest (garbage, ``[1, 2]``, keys missing)."""
        path = self.path / "manifest.json"
        if not path.exists() and not path.is_symlink():
            return None
        problem: str | None
        try:
            data = json.loads(places.read_own(path) or b"")
        except places.NotOwn:
            problem = f"expected swarmctl's manifest file, got {places.kind(path)}"
        except (OSError, ValueError) as exc:
            problem = f"expected JSON, got unreadable text ({type(exc).__name__})"
        else:
            problem = manifest_problem(data)
            if problem is None:
                return data
        raise Damaged([f"{path}: {problem}; the plan of {self.path} is lost: restore the file, or if the directory "
                       "holds runs of this spec move it away and rerun (its run records are reused), or pass "
                       "--force to start over"])

    def plan_keys(self, manifest: dict) -> list[str]:
        """The run keys of the manifest's plan, in order (from ``plan.parquet``); raises :class:`Damaged`
        when that file is gone or is not the one the manifest names."""
        path = self.path / PLAN
        expected = manifest["plan"]
        try:
            if sha256_of(path) != expected.get("sha256"):
                raise ValueError("expected the SHA-256 that manifest.json records, got another")
            keys = pq.read_table(path, columns=["run_key"])["run_key"].to_pylist()
            if len(keys) != expected["runs"]:
                raise ValueError(f"expected {expected['runs']} runs, got {len(keys)}")
            if expected.get("sha256_keys", keys_digest(keys)) != keys_digest(keys):
                raise ValueError("expected the run keys whose digest manifest.json records, got others")
        except (OSError, ValueError, pa.ArrowException) as exc:
            raise Damaged([f"{path}: {exc}; the plan of {self.path} is lost: restore the file, or move the "
                           "directory away and rerun (its run records are reused), or pass --force to start "
                           "over"]) from None
        return keys

    def plan_points(self) -> dict[int, dict]:
        """Each grid point's swept values, from ``plan.parquet`` (empty without one)."""
        path = self.path / PLAN
        if not path.is_file():
            return {}
        columns = pq.read_table(path, columns=["grid_index", "params"]).to_pydict()
        points = dict(zip(columns["grid_index"], columns["params"], strict=True))
        return {int(i): json.loads(p) for i, p in points.items()}

    def legacy(self) -> bool:
        """True for a directory of an older layout (top-level tables, or one folder per run)."""
        return (self.path / "runs.parquet").exists() or (
            self.parts.is_dir() and any(self.parts.glob("*/record.json")))

    def batches(self) -> list[Path]:
        """The batch folders of ``parts/`` (swarmctl's names only)."""
        if not self.parts.is_dir() or self.parts.is_symlink():
            return []
        return sorted(p for p in self.parts.iterdir() if KEY.fullmatch(p.name) and p.is_dir() and not p.is_symlink())

    def committed(self) -> Committed:
        """Every committed record of the directory, and what is wrong with the records files."""
        found = Committed()
        for batch in self.batches():
            path = batch / RECORDS
            if not path.exists() and not path.is_symlink():
                continue
            try:
                lines = path.read_bytes().splitlines()
            except OSError as exc:
                found.problems.append((path, f"expected a batch's records, got unreadable file "
                                             f"({type(exc).__name__})"))
                found.damaged.append((path, 0, None))
                continue
            for number, line in enumerate(lines, 1):
                record, problem = parse_record(line)
                if record is None:
                    found.problems.append((path, f"line {number}: {problem}"))
                    found.damaged.append((path, number, _named_key(line)))
                    continue
                known = found.records.get(record.run_key)
                # A run computed again (damage, --retry-failed) has a later record in another batch.
                if known is None or record.started_at >= known.started_at:
                    found.records[record.run_key] = record
                    found.batch_of[record.run_key] = batch.name
        return found

    def made_by_swarmctl(self) -> bool:
        """Whether swarmctl made this directory: its manifest says so (``format``, or the
        ``swarmctl_version`` of the manifests before it), or, when the manifest is unreadable, the
        directory holds swarmctl's plan file or committed records."""
        try:
            data = json.loads(places.read_own(self.path / "manifest.json") or b"null")
        except (OSError, ValueError, SwarmctlError):
            data = None
        if isinstance(data, dict) and (data.get("format") == FORMAT or "swarmctl_version" in data):
            return True
        return places.kind(self.path / PLAN) == "a file" or any((b / RECORDS).is_file() for b in self.batches()) \
            or self.legacy()

    def clear(self) -> None:
        """Remove every output of an earlier experiment (``--force``): only the names swarmctl
        writes (module docstring); any other file, and the folders holding one, stay. Refused
        (nothing removed) in a directory that swarmctl did not make (:meth:`made_by_swarmctl`)."""
        if not self.made_by_swarmctl():
            raise Refused(f"--force: {self.path} holds a manifest.json that swarmctl did not write (its manifest "
                          "does not say so, and it has no plan or run records of swarmctl); expected a results "
                          "directory swarmctl made, nothing was removed: choose another --out")
        def remove(path: Path) -> None:
            if path.is_file() or path.is_symlink():
                path.unlink(missing_ok=True)

        def prune(folder: Path) -> None:
            with contextlib.suppress(OSError):
                folder.rmdir()  # only when empty

        self._remove_temporaries()
        for batch in self.batches():
            for name in (*PART_FILES, "record.json"):  # record.json: a run's folder of the older layout
                remove(batch / name)
            prune(batch)
        if self.parts.is_dir() and not self.parts.is_symlink():
            prune(self.parts)
        if self.recordings.is_dir() and not self.recordings.is_symlink():
            for file in self.recordings.iterdir():
                if file.suffix == ".rrd" and KEY.fullmatch(file.stem):
                    remove(file)
            prune(self.recordings)
        for name in DATASETS:
            if (self.path / name).is_dir() and not (self.path / name).is_symlink():
                remove(self.path / name / PART)
                prune(self.path / name)
        for name in ("manifest.json", "history.jsonl", CHECKSUMS, PLAN, *LEGACY):
            remove(self.path / name)

    # --- writing a batch (in any process) -----------------------------------------

    def write_part(self, batch: str, name: str, table: pa.Table) -> None:
        """The batch's rows of the dataset ``name``, one file written atomically."""
        options = parquet_options(table.schema)
        places.own_dir(self.path, self.parts / batch)
        write_with(self.parts / batch / f"{name}.parquet", lambda tmp: pq.write_table(table, tmp, **options))

    def trajectory_part(self, batch: str):
        """The batch's trajectories file, streamed while its runs go (``close()`` to finish)."""
        from swarmctl.io.stream import TrajectoryPart

        places.own_dir(self.path, self.parts / batch)
        return TrajectoryPart(self.parts / batch / "trajectories.parquet")

    def commit(self, batch: str, records: list[RunRecord]) -> None:
        """The batch's records, written last and at once: from now on its runs are done (or failed)."""
        for guard in RECORD_GUARDS:
            guard()
        places.own_dir(self.path, self.parts / batch)
        write_bytes(self.parts / batch / RECORDS, b"".join(record.line() for record in records))

    def remove_stray_parts(self) -> None:
        """Dataset parts of batches that never committed (killed between their parts and their records):
        their runs are not done, and the next batch that computes them writes its own."""
        for batch in self.batches():
            if not (batch / RECORDS).exists():
                for name in TABLES:
                    (batch / f"{name}.parquet").unlink(missing_ok=True)
                with contextlib.suppress(OSError):
                    batch.rmdir()

    # --- the datasets ---------------------------------------------------------------

    def compact(self, keys: list[str], runs: pa.Table, trajectories: bool, committed: Committed) -> None:
        """Rebuild the datasets for the runs ``keys`` and drop the parts compacted.

        A run's rows come from its batch's part if they are there, else from the current dataset
        (runs compacted by an earlier invocation) when that file can be trusted (not in
        ``committed.untrusted``, found by the check before it, and matching checksums.json). The new file
        streams the current dataset's rows, then each batch's part, a row group at a time, so
        memory stays at one row group. Steps and trajectories are replaced first and the runs table
        last, so the runs table never lists a run whose rows are missing. Each new file is re-read
        (schema, rows per run) and its SHA-256 recorded before it is renamed into place; parts are
        deleted only once all of them are in place.
        """
        sums = self.checksums()
        names = TABLES if trajectories else tuple(t for t in TABLES if t != "trajectories")
        wanted = set(keys)
        rows = [key for key in keys if committed.records[key].status != FAILED]  # a failed run has no rows
        spent: list[Path] = []
        jobs: list[tuple[str, Callable[[Path], dict[str, int]], pa.Schema]] = []
        for name in names:
            schema = SCHEMAS[name]
            old = self.path / name / PART
            trusted = old.is_file() and name not in committed.untrusted and sums.matches(f"{name}/{PART}") is not False
            parts = self._parts(name, rows, committed)
            if trusted:
                # Runs of the directory that this plan leaves out (a smaller grid) go back to their
                # batches' parts first, so that no finished run's rows are ever lost.
                out = [key for key in key_counts(pq.ParquetFile(old))
                       if key not in wanted and key in committed.batch_of]
                for batch in sorted({committed.batch_of[key] for key in out}):
                    own = [key for key in out if committed.batch_of[key] == batch]
                    part = self.parts / batch / f"{name}.parquet"
                    back = [(old, own)] + ([(part, list(key_counts(pq.ParquetFile(part))))] if part.is_file() else [])
                    self._rewrite(part, schema, back)
            # The runs in plan order, in segments of consecutive runs whose rows are in one file.
            where = {key: self.parts / batch / f"{name}.parquet" for batch, own in parts.items() for key in own}
            sources: list[tuple[Path, list[str]]] = []
            for key in rows:
                path = where.get(key, old if trusted else None)
                if path is None:
                    continue
                if sources and sources[-1][0] == path:
                    sources[-1][1].append(key)
                else:
                    sources.append((path, [key]))
            jobs.append((name, functools.partial(copy_runs, schema=schema, sources=sources, fix=self._fix,
                                                 damaged=Damaged), schema))
            spent += [self.parts / batch / f"{name}.parquet" for batch in parts]
        self._replace(sums, jobs)
        if not trajectories:
            (self.path / "trajectories" / PART).unlink(missing_ok=True)
            sums.forget(f"trajectories/{PART}")
            with contextlib.suppress(OSError):
                (self.path / "trajectories").rmdir()  # only when empty: never another's file
        self._replace(sums, [("runs", lambda tmp: self._write_table(tmp, runs), runs.schema)])
        committed.untrusted = set()
        for part in spent:  # a part keeps only the rows of runs this plan leaves out, for the plan that has them
            out = [key for key in key_counts(pq.ParquetFile(part))
                   if key not in wanted and committed.batch_of.get(key) == part.parent.name]
            if out:
                self._rewrite(part, SCHEMAS[part.stem], [(part, out)])
            else:
                part.unlink()
        self._drop_superseded(committed)

    def _drop_superseded(self, committed: Committed) -> None:
        """Drop the damaged record lines whose run was computed again since (its valid record is in a batch
        committed after the damaged file last changed), so that a repaired directory checks clean."""
        for path in dict.fromkeys(path for path, _, _ in committed.damaged):
            try:
                lines = path.read_bytes().splitlines(keepends=True)
                since = path.stat().st_mtime_ns
            except OSError:
                continue
            kept = []
            for line in lines:
                key = None if parse_record(line)[0] is not None else _named_key(line)
                batch = committed.batch_of.get(key) if key in committed.records else None
                if batch is None or batch == path.parent.name or \
                        (self.parts / batch / RECORDS).stat().st_mtime_ns <= since:
                    kept.append(line)
            if len(kept) < len(lines):
                write_bytes(path, b"".join(kept))

    def _rewrite(self, part: Path, schema: pa.Schema, sources: list[tuple[Path, list[str]]]) -> None:
        """Replace a batch's part with the rows of ``sources`` (which may include the part itself)."""
        with atomic_path(part) as tmp:
            copy_runs(tmp, schema, sources, self._fix, Damaged)

    def _parts(self, name: str, keys: list[str], committed: Committed) -> dict[str, set[str]]:
        """Batch -> the runs of ``keys`` whose rows of the dataset ``name`` are in that batch's part
        (a part's rows of a run whose record is in a later batch are not that run's any more)."""
        parts: dict[str, set[str]] = {}
        for batch in dict.fromkeys(committed.batch_of[k] for k in keys if k in committed.batch_of):
            path = self.parts / batch / f"{name}.parquet"
            if path.is_file():
                try:
                    present = key_counts(pq.ParquetFile(path))
                except (OSError, pa.ArrowException) as exc:
                    if is_full(exc):
                        raise full(path, exc) from None
                    raise Damaged([f"{path}: expected a Parquet part, got {type(exc).__name__}: {str(exc)[:80]}; "
                                   f"rerun swarmctl run SPEC --out {self.path} to recompute its runs (nothing was "
                                   "replaced)"]) from None
                own = {k for k in present if committed.batch_of.get(k) == batch}
                if own & set(keys):
                    parts[batch] = own & set(keys)
        return parts

    @property
    def _fix(self) -> str:
        return f"rerun swarmctl run SPEC --out {self.path} to recompute them (nothing was replaced)"

    def checksums(self) -> Checksums:
        try:
            return Checksums.load(self.path)
        except ChecksumsError:
            return Checksums(self.path)  # rewritten whole by this compaction

    def _replace(self, sums: Checksums, jobs: list[tuple[str, Callable[[Path], dict[str, int]], pa.Schema]]) -> None:
        """Write each dataset ``name`` with ``write(tmp) -> rows per run key``, side by side in two threads
        (pyarrow releases the GIL while it reads and encodes), fsync, re-read and check each; then, in
        order, record its checksum as pending, rename it into place and settle the checksum. If one
        cannot be written, none is renamed; no temporary is left either way."""
        tmps = {name: self.path / name / f".{PART}.tmp-{os.getpid()}" for name, _, _ in jobs}
        try:
            with ThreadPoolExecutor(max_workers=2) as pool:
                futures = [pool.submit(self._prepare, tmps[name], write, schema) for name, write, schema in jobs]
                entries = [future.result() for future in futures]
            for (name, _, _), entry in zip(jobs, entries, strict=True):
                with _naming(self.path / name / PART):
                    sums.expect(f"{name}/{PART}", entry)
                    os.replace(tmps[name], self.path / name / PART)
                    sums.settle(f"{name}/{PART}")
        finally:
            for tmp in tmps.values():
                tmp.unlink(missing_ok=True)

    def _prepare(self, tmp: Path, write: Callable[[Path], dict[str, int]], schema: pa.Schema) -> dict:
        with _naming(tmp.with_name(PART)):
            tmp.parent.mkdir(parents=True, exist_ok=True)
            counts = write(tmp)
            with open(tmp, "rb") as handle:
                os.fsync(handle.fileno())
            self._reread(tmp, tmp.with_name(PART), schema, counts)
            return entry_of(tmp)

    @staticmethod
    def _reread(tmp: Path, target: Path, schema: pa.Schema, counts: dict[str, int]) -> None:
        try:
            written = pq.ParquetFile(tmp)
            same = written.schema_arrow.remove_metadata().equals(schema.remove_metadata())
            found = key_counts(written)
        except (OSError, pa.ArrowException):
            same, found = False, {}
        if not same or found != {k: n for k, n in counts.items() if n}:
            raise Damaged([f"{target}: expected the new file to read back as written ({sum(counts.values())} rows of "
                           f"{len(counts)} runs), got {'another schema' if not same else 'other rows'}; nothing was "
                           "replaced and the run parts are kept: check the disk, then run swarmctl compact again"])

    @staticmethod
    def _write_table(tmp: Path, table: pa.Table) -> dict[str, int]:
        pq.write_table(table, tmp, **parquet_options(table.schema))
        return dict(Counter(table["run_key"].to_pylist()))

    def needs_compaction(self, keys: list[str], committed: Committed) -> bool:
        """True when the datasets do not hold exactly the runs ``keys``: a run's rows are still in
        its batch's part, there are no datasets yet, one of them is damaged, or they were built
        for another plan of the same experiment (a larger grid, more repetitions)."""
        runs = self.path / "runs" / PART
        if not runs.is_file() or committed.untrusted:
            return True
        try:
            sums = Checksums.load(self.path)
        except ChecksumsError:
            return True
        if any((self.path / name / PART).is_file() and not sums.has(f"{name}/{PART}") for name in DATASETS):
            return True  # checksums.json lost or emptied: rewritten by the compaction
        if any(self._parts(name, [k for k in keys if k in committed.records and committed.records[k].status != FAILED],
                           committed) for name in TABLES):
            return True
        try:
            return pq.read_table(runs, columns=["run_key"])["run_key"].to_pylist() != list(keys)
        except (OSError, pa.ArrowException):
            return True


@contextlib.contextmanager
def _naming(target: Path) -> Iterator[None]:
    """A full disk while ``target`` is written or renamed raises DiskFull naming it."""
    try:
        yield
    except OSError as exc:
        if is_full(exc):
            raise full(target, exc) from None
        raise
