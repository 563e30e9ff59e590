"""A results directory that survives crashes, resumes, and is read as one dataset.

Its layout, which names are swarmctl's (``clear`` removes those and nothing else) and how
compaction replaces a dataset are docs/results-layout.md. Every file is written under a dot-name
and renamed into place (``swarmctl.io.atomic``), so ``kill -9`` at any moment leaves only complete
runs and stray temporaries, which the next run removes (only the names it writes, where it writes
them: ``_TEMPORARIES``). A run is done when its ``record.json`` exists and says so.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from swarmctl.core.errors import SwarmctlError
from swarmctl.io.atomic import atomic_path, write_bytes, write_with
from swarmctl.io.checksums import NAME as CHECKSUMS
from swarmctl.io.checksums import Checksums, ChecksumsError, entry_of
from swarmctl.io.records import KEY, manifest_problem, marked, record_problem
from swarmctl.io.tables import AGENTS_SCHEMA, GOALS_SCHEMA, STEPS_SCHEMA, TRAJECTORIES_SCHEMA, parquet_options

PART = "part-00000.parquet"
TABLES = ("steps", "trajectories", "goals", "agents")
SCHEMAS = {"steps": STEPS_SCHEMA, "trajectories": TRAJECTORIES_SCHEMA, "goals": GOALS_SCHEMA, "agents": AGENTS_SCHEMA}
DATASETS = ("runs", *TABLES)
#: The files of ``parts/<key>/`` (and the legacy top-level files of the layout before datasets).
PART_FILES = ("record.json", "steps.parquet", "goals.parquet", "trajectories.parquet", "agents.parquet")
LEGACY = ("runs.parquet", "steps.parquet", "trajectories.parquet")


#: Called before every record is written, in the writing process; a pool worker installs one
#: that ends it when the sweep that started it is gone (``swarmctl.experiment.executors``).
RECORD_GUARDS: list[Callable[[], None]] = []


class Refused(SwarmctlError):
    """The directory cannot be used as it is (the message says why and what to do)."""


class Busy(Refused):
    """Another swarmctl process holds the directory."""


class Damaged(SwarmctlError):
    """Files of the directory are not what swarmctl wrote (``lines``: one per problem, path and what to do)."""

    code = 1


#: The temporaries this program writes (``.NAME.tmp-PID`` beside NAME, ``swarmctl.io.atomic``),
#: by folder below the results directory: only these are removed after a crash.
_TEMPORARIES = {
    ".": re.compile(r"\.(manifest|checksums)\.json\.tmp-\d+"),
    "dataset": re.compile(r"\.part-00000\.parquet\.tmp-\d+"),
    "parts": re.compile(r"\.(record\.json|(steps|goals|trajectories|agents)\.parquet)\.tmp-\d+"),
    "recordings": re.compile(r"\.[0-9a-f]{16}\.rrd\.tmp-\d+"),
}


def key_counts(source: pq.ParquetFile) -> dict[str, int]:
    """Rows per run key of a Parquet file, in file order: from each row group's statistics when it
    holds one run (as compaction writes them), else by reading that group's ``run_key`` column."""
    counts: dict[str, int] = {}
    column = source.schema_arrow.get_field_index("run_key")
    for index in range(source.num_row_groups):
        group = source.metadata.row_group(index)
        stats = group.column(column).statistics if column >= 0 else None
        if stats is not None and stats.has_min_max and stats.min == stats.max and group.num_rows:
            key = stats.min.decode() if isinstance(stats.min, bytes) else stats.min
            counts[key] = counts.get(key, 0) + group.num_rows
            continue
        for item in source.read_row_group(index, columns=["run_key"])["run_key"].value_counts().to_pylist():
            counts[item["values"]] = counts.get(item["values"], 0) + item["counts"]
    return counts


class ResultsDir:
    """One experiment's results directory."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.parts = self.path / "parts"
        self.recordings = self.path / "recordings"
        #: Dataset names whose current file the check before compaction found damaged (never read).
        self.untrusted: set[str] = set()

    # --- exclusive use ----------------------------------------------------------

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the directory exclusively (an advisory ``flock``; released when the process dies)."""
        self.path.mkdir(parents=True, exist_ok=True)
        try:  # never through a link: the lock file is truncated and written below
            fd = os.open(self.path / ".lock", os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        except OSError as exc:
            if exc.errno != errno.ELOOP:
                raise
            raise Refused(f"--out: {self.path / '.lock'} is a symbolic link; expected swarmctl's own lock file, "
                          "remove the link or choose another --out") from None
        handle = os.fdopen(fd, "r+")
        try:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.seek(0)
                holder = handle.read().strip() or "another process"
                raise Busy(f"--out: {self.path} is in use by another swarmctl run ({holder}); expected a directory "
                           "no other run is writing to, wait for it or choose another --out") from None
            handle.seek(0)
            handle.truncate()
            handle.write(f"pid {os.getpid()}\n")
            handle.flush()
            self._remove_temporaries()
            yield
        finally:
            handle.close()

    def holder(self) -> str | None:
        """Who holds the directory's lock now (None when nobody does); opens nothing through a link."""
        try:
            fd = os.open(self.path / ".lock", os.O_RDONLY | os.O_NOFOLLOW)
        except OSError:
            return None
        with os.fdopen(fd) as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                return handle.read().strip() or "another process"
            fcntl.flock(handle, fcntl.LOCK_UN)
        return None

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
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            problem = f"expected JSON, got unreadable text ({type(exc).__name__})"
        else:
            problem = manifest_problem(data)
            if problem is None:
                return data
        raise Damaged([f"{path}: {problem}; the plan of {self.path} is lost: restore the file, or if the directory "
                       "holds runs of this spec move it away and rerun (its run records are reused), or pass "
                       "--force to start over"])

    def record(self, key: str) -> dict | None:
        """The run's record; None when it has none or when its record.json is not a valid record
        (damage: :meth:`read_record` says what is wrong)."""
        record, problem = self.read_record(key)
        return record if problem is None else None

    def read_record(self, key: str) -> tuple[dict | None, str | None]:
        """``(record, None)``, ``(None, None)`` without a record, or ``(None, what is wrong)``."""
        path = self.parts / key / "record.json"
        if not path.exists() and not path.is_symlink():
            return None, None
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            return None, f"expected a JSON run record, got unreadable text ({type(exc).__name__})"
        problem = record_problem(key, data)
        return (data, None) if problem is None else (None, problem)

    def records(self, keys: list[str]) -> dict[str, dict]:
        """The valid records of those runs that have one (a damaged record is not "done")."""
        return {key: record for key in keys if (record := self.record(key)) is not None}

    def clear(self) -> None:
        """Remove every output of an earlier experiment (``--force``): only the names swarmctl
        writes (module docstring); any other file, and the folders holding one, stay."""
        def remove(path: Path) -> None:
            if path.is_file() or path.is_symlink():
                path.unlink(missing_ok=True)

        def prune(folder: Path) -> None:
            with contextlib.suppress(OSError):
                folder.rmdir()  # only when empty

        self._remove_temporaries()
        if self.parts.is_dir() and not self.parts.is_symlink():
            for part in self.parts.iterdir():
                if KEY.fullmatch(part.name) and part.is_dir() and not part.is_symlink():
                    for name in PART_FILES:
                        remove(part / name)
                    prune(part)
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
        for name in ("manifest.json", "history.jsonl", CHECKSUMS, *LEGACY):
            remove(self.path / name)

    # --- writing one run (in any process) ----------------------------------------

    def write_part(self, key: str, name: str, table: pa.Table) -> None:
        options = parquet_options(table.schema)
        write_with(self.parts / key / f"{name}.parquet", lambda tmp: pq.write_table(table, tmp, **options))

    def trajectory_writer(self, key: str, n_agents: int, every: int):
        """A frame recorder that streams the run's trajectories to its part file (``close()`` to finish)."""
        from swarmctl.io.stream import TrajectoryWriter

        return TrajectoryWriter(self.parts / key / "trajectories.parquet", key, n_agents, every)

    def write_record(self, key: str, record: dict) -> None:
        """The run's record, written last: from now on the run is done (or failed)."""
        for guard in RECORD_GUARDS:
            guard()
        write_bytes(self.parts / key / "record.json",
                    (json.dumps(marked(record), indent=1, sort_keys=True) + "\n").encode())

    # --- the datasets ---------------------------------------------------------------

    def compact(self, keys: list[str], runs: pa.Table, trajectories: bool) -> None:
        """Rebuild the datasets for the runs ``keys`` (in this order) and drop compacted parts.

        Each run's rows come from its part file if there is one, else from the current
        dataset (runs compacted by an earlier invocation) when that file can be trusted
        (not in ``self.untrusted``, set by the check before it, and matching checksums.json).
        Steps and trajectories are replaced first and the runs table last, so the runs table
        never lists a run whose rows are missing. Each new file is re-read (schema, rows per
        run) and its SHA-256 recorded before it is renamed into place; parts are deleted only
        once all of them are in place.
        """
        sums = self.checksums()
        names = TABLES if trajectories else tuple(t for t in TABLES if t != "trajectories")
        for name in names:
            schema = SCHEMAS[name]
            old = self.path / name / PART
            trusted = old.is_file() and name not in self.untrusted and sums.matches(f"{name}/{PART}") is not False
            old_keys = set(pq.read_table(old, columns=["run_key"])["run_key"].to_pylist()) if trusted else set()
            # Runs of the directory that this plan leaves out (a smaller grid) go back to
            # their part files first, so that no finished run's rows are ever lost.
            for key in old_keys - set(keys):
                if not (self.parts / key / f"{name}.parquet").is_file():
                    self.write_part(key, name, self._rows_of(old, key, schema))
            self._replace(sums, name, lambda tmp, name=name, schema=schema, old=old, old_keys=old_keys:
                          self._concatenate(tmp, name, schema, keys, old, old_keys), schema)
        if not trajectories:
            (self.path / "trajectories" / PART).unlink(missing_ok=True)
            sums.forget(f"trajectories/{PART}")
            with contextlib.suppress(OSError):
                (self.path / "trajectories").rmdir()  # only when empty: never another's file
        self._replace(sums, "runs", lambda tmp: self._write_table(tmp, runs), runs.schema)
        self.untrusted = set()
        for key in keys:
            for name in TABLES:
                (self.parts / key / f"{name}.parquet").unlink(missing_ok=True)

    def checksums(self) -> Checksums:
        try:
            return Checksums.load(self.path)
        except ChecksumsError:
            return Checksums(self.path)  # rewritten whole by this compaction

    def _replace(self, sums: Checksums, name: str, write, schema: pa.Schema) -> None:
        """Write the dataset ``name`` with ``write(tmp) -> rows per run key``, re-read and check it,
        record its checksum as pending, rename it into place, settle the checksum."""
        target = self.path / name / PART
        with atomic_path(target) as tmp:
            counts = write(tmp)
            self._reread(tmp, target, schema, counts)
            sums.expect(f"{name}/{PART}", entry_of(tmp))
        sums.settle(f"{name}/{PART}")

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

    def _concatenate(self, tmp: Path, name: str, schema: pa.Schema, keys: list[str], old: Path,
                     old_keys: set[str]) -> dict[str, int]:
        """Write the dataset ``name`` for ``keys`` to ``tmp``, one run's row groups at a time
        (from its part, else from the current dataset), so memory stays at one chunk; the rows
        written per run."""
        counts: dict[str, int] = {}
        with pq.ParquetWriter(tmp, schema, **parquet_options(schema)) as writer:
            for key in keys:
                part = self.parts / key / f"{name}.parquet"
                counts[key] = 0
                if part.is_file():
                    try:
                        source = pq.ParquetFile(part)
                        for group in range(source.num_row_groups):
                            rows = source.read_row_group(group).cast(schema)
                            writer.write_table(rows)
                            counts[key] += len(rows)
                    except (OSError, pa.ArrowException) as exc:
                        raise Damaged([f"{part}: expected a Parquet part of run {key}, got {type(exc).__name__}: "
                                       f"{str(exc)[:80]}; rerun swarmctl run SPEC --out {self.path} to recompute "
                                       "it (nothing was replaced)"]) from None
                elif key in old_keys:
                    rows = self._rows_of(old, key, schema)
                    writer.write_table(rows)
                    counts[key] += len(rows)
        return counts

    @staticmethod
    def _rows_of(path: Path, key: str, schema: pa.Schema) -> pa.Table:
        return pq.read_table(path, schema=schema, filters=[("run_key", "==", key)]).cast(schema)

    def needs_compaction(self, keys: list[str]) -> bool:
        """True when the datasets do not hold exactly the runs ``keys``: a run's tables are
        still in its part files, there are no datasets yet, one of them is damaged, or they
        were built for another plan of the same experiment (a larger grid, more repetitions)."""
        runs = self.path / "runs" / PART
        if not runs.is_file() or self.untrusted:
            return True
        if any((self.parts / key / f"{name}.parquet").is_file() for key in keys for name in TABLES):
            return True
        try:
            return pq.read_table(runs, columns=["run_key"])["run_key"].to_pylist() != list(keys)
        except (OSError, pa.ArrowException):
            return True
