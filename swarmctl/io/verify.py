"""Is a results directory what swarmctl wrote? (``swarmctl check``, and ``run``/``compact`` before they trust it.)

What is checked, and what each command does about it, is docs/results-layout.md. Each problem is a line
with the path and what to do. A run whose record is damaged or whose rows are gone is *lost*; a file in a
dataset folder that swarmctl did not write is *foreign*: readers of the folder would merge it in.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from swarmctl.io import places
from swarmctl.io.checksums import NAME as CHECKSUMS
from swarmctl.io.checksums import Checksums, ChecksumsError
from swarmctl.io.manifest import HISTORY, history_problems
from swarmctl.io.records import RUNS_SCHEMA, RunRecord
from swarmctl.io.rows import key_counts
from swarmctl.io.store import DATASETS, PART, RECORDS, SCHEMAS, TABLES, Committed, Damaged, Refused, ResultsDir
from swarmctl.io.tables import METRICS
from swarmctl.sim.stop import FAILED


@dataclass
class Problem:
    """One thing wrong: where, what (``expected ..., got ...``), what to do; ``kind`` groups them."""

    path: Path
    what: str
    fix: str
    kind: str  # manifest | foreign | checksums | record | dataset | lost | parts

    def line(self) -> str:
        return f"{self.path}: {self.what}; {self.fix}"


@dataclass
class Report:
    manifest: dict
    committed: Committed  # the valid records (those of the plan's runs that are lost are still in it)
    problems: list[Problem] = field(default_factory=list)
    lost: set[str] = field(default_factory=set)  # runs of the plan to compute again
    untrusted: set[str] = field(default_factory=set)  # datasets whose file must not be read
    checked: int = 0  # dataset files whose checksum matched
    planned: frozenset[str] = frozenset()  # the plan's runs

    def of(self, *kinds: str) -> list[Problem]:
        return [p for p in self.problems if p.kind in kinds]

    @property
    def records(self) -> dict[str, RunRecord]:
        """The records of the plan's runs that are not lost."""
        return {k: r for k, r in self.committed.records.items() if k in self.planned and k not in self.lost}


def foreign_files(root: Path) -> list[Path]:
    """Entries of the dataset folders that swarmctl did not write and ``pandas.read_parquet(DIR)``
    would read (names starting with ``.`` or ``_`` are skipped by the readers, so they are left alone)."""
    found = []
    for name in DATASETS:
        folder = root / name
        if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
            found.append(folder)
        elif folder.is_dir():
            found += [entry for entry in sorted(folder.iterdir()) if not entry.name.startswith((".", "_"))
                      and (entry.name != PART or entry.is_symlink() or not entry.is_file())]
    return found


def refuse_foreign(root: Path) -> None:
    """Raise :class:`Refused` (exit 2) naming the first foreign file of the dataset folders."""
    found = foreign_files(root)
    if found:
        more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
        raise Refused(f"{found[0]}: expected only swarmctl's {found[0].parent.name}/{PART} in a dataset folder, got "
                      f"another file{more}, which readers of the folder would merge into the dataset; move it "
                      "out of the results directory and run again")


def _schema_problem(name: str, schema: pa.Schema) -> str | None:
    if name == "runs":
        fixed = pa.schema(list(schema)[:len(RUNS_SCHEMA)])
        if not fixed.remove_metadata().equals(RUNS_SCHEMA.remove_metadata()):
            return f"expected the runs table's columns {', '.join(RUNS_SCHEMA.names[:3])}, ... first, got " \
                   f"{', '.join(schema.names[:3])}, ..."
        for f in schema:
            if f.name in METRICS and f.type != METRICS[f.name][0]:
                return f"expected metric {f.name} of type {METRICS[f.name][0]}, got {f.type}"
        return None
    if not schema.remove_metadata().equals(SCHEMAS[name].remove_metadata()):
        return f"expected the {name} columns {', '.join(SCHEMAS[name].names)}, got {', '.join(schema.names)}"
    return None


def _dataset(report: Report, root: Path, name: str, sums: Checksums, hint: str) -> list[str] | None:
    """The run keys of each row of the dataset ``name`` (None when it has no file or it is damaged)."""
    path = root / name / PART
    if not path.is_file():
        return None
    fix = f"{hint} to recompute the runs it held (or --force to start over)"
    try:
        match = sums.matches(f"{name}/{PART}")
        if match is False:
            raise ValueError("expected the SHA-256 that checksums.json records, got another (damaged or "
                             "changed after compaction)")
        source = pq.ParquetFile(path)
        problem = _schema_problem(name, source.schema_arrow)
        if problem:
            raise ValueError(problem)
        keys = source.read(columns=["run_key"])["run_key"].to_pylist() if name == "runs" else list(key_counts(source))
    except (OSError, pa.ArrowException) as exc:
        report.problems.append(Problem(path, f"expected a Parquet file, got {type(exc).__name__}: "
                                             f"{str(exc)[:80]}", fix, "dataset"))
    except ValueError as exc:
        report.problems.append(Problem(path, str(exc), fix, "dataset"))
    else:
        report.checked += bool(match)
        return keys
    report.untrusted.add(name)
    return None


def _part_ok(path: Path, name: str) -> str | None:
    try:
        return _schema_problem(name, pq.ParquetFile(path).schema_arrow)
    except (OSError, pa.ArrowException) as exc:
        return f"expected a Parquet part, got {type(exc).__name__}: {str(exc)[:80]}"


def inspect(store: ResultsDir, manifest: dict, keys: list[str]) -> Report:
    """Everything that is wrong with ``store`` for its plan ``manifest`` (already read and valid), whose
    runs are ``keys``."""
    root = store.path
    committed = store.committed()
    report = Report(manifest, committed, planned=frozenset(keys))
    source = manifest.get("spec_source")
    overrides = [o for o in manifest.get("overrides") or [] if isinstance(o, str)]
    hint = f"rerun swarmctl run {' '.join([source if isinstance(source, str) else 'SPEC', *overrides])} --out {root}"
    compact = f"run swarmctl compact {root}"
    report.problems += [Problem(p, f"expected only swarmctl's {PART}, got a file swarmctl did not write", "move it "
                                "out of the results directory (readers of the folder would merge it in)", "foreign")
                        for p in foreign_files(root)]
    try:
        sums = Checksums.load(root)
    except ChecksumsError as exc:
        report.problems.append(Problem(root / CHECKSUMS, str(exc), f"{compact} to rewrite it", "checksums"))
        sums = Checksums(root)
    report.problems += [Problem(path, problem, f"{hint} to recompute its runs", "record")
                        for path, problem in committed.problems]
    for key in keys:
        record = committed.records.get(key)
        if record is not None and record.spec_hash != manifest["spec_hash"]:
            path = store.parts / committed.batch_of[key] / RECORDS
            report.problems.append(Problem(path, f"expected spec_hash {manifest['spec_hash']} (the manifest's) for run "
                                           f"{key}, got {record.spec_hash}", f"{hint} to recompute the run", "record"))
            report.lost.add(key)
    found = {name: _dataset(report, root, name, sums, hint) for name in DATASETS}
    runs = found["runs"]
    expected = [k for k in keys if k in committed.records and k not in report.lost]
    if runs is not None and runs != expected and not report.lost:
        report.problems.append(Problem(root / "runs" / PART, f"expected the {len(expected)} runs of the plan that "
                                       f"have records, got {len(runs)} rows", compact, "parts"))
    held = {name: set(rows) for name, rows in found.items() if rows is not None}
    in_parts: dict[tuple[str, str], set[str] | None] = {}  # (batch, dataset) -> the runs its part holds

    def part_keys(batch: str, name: str) -> set[str] | None:
        if (batch, name) not in in_parts:
            part = store.parts / batch / f"{name}.parquet"
            if not part.is_file():
                in_parts[batch, name] = None
            else:
                problem = _part_ok(part, name)
                in_parts[batch, name] = set(key_counts(pq.ParquetFile(part))) if problem is None else set()
                if problem:
                    report.problems.append(Problem(part, problem, f"{hint} to recompute its runs", "record"))
                else:
                    report.problems.append(Problem(part, f"expected it compacted into {name}/, got a batch's part",
                                                   compact, "parts"))
        return in_parts[batch, name]

    for key in expected:
        record = committed.records[key]
        if record.status == FAILED:
            continue
        for name in [t for t in TABLES if t != "trajectories" or record.trajectory_every is not None]:
            own = part_keys(committed.batch_of[key], name)
            if own is not None and key in own:
                continue
            if name in report.untrusted or name not in held or (name != "goals" and key not in held[name]):
                where = root / name / PART if (root / name / PART).is_file() else root / name
                report.problems.append(Problem(where, f"expected the {name} rows of run {key} (recorded "
                                               f"{record.status}), got none", f"{hint} to recompute it", "lost"))
                report.lost.add(key)
    committed.untrusted = set(report.untrusted)  # what compaction must not read
    return report


@dataclass
class CheckResult:
    """What ``swarmctl check`` found: the problems (deduplicated by their line) and the counts."""

    root: Path
    problems: list[Problem]
    counts: dict[str, int]  # planned, done, failed, todo, datasets, checksums_match (empty: no manifest)

    @property
    def lines(self) -> list[str]:
        return [p.line() for p in self.problems]

    @property
    def summary(self) -> str:
        c = self.counts
        return (f"{self.root}: OK: {c['planned']} runs planned, {c['done']} done, {c['failed']} failed, "
                f"{c['todo']} to run; {c['datasets']} datasets, {c['checksums_match']} checksums match")


def check_results(root: Path) -> CheckResult:
    """``swarmctl check``; raises :class:`Refused` when ``root`` is not a results directory or
    another process is writing it."""
    store = ResultsDir(root)
    if not root.is_dir() or not (root / "manifest.json").exists():
        raise Refused(f"RESULTS_DIR: expected a results directory with manifest.json, got {root}"
                      + ("" if root.is_dir() else " (not a directory)"))
    holder = store.holder()
    if holder is not None:
        raise Refused(f"RESULTS_DIR: {root} is in use by another swarmctl run ({holder}); expected a directory no "
                      "run is writing to, check it when that run has finished")
    misplaced = places.problems(root)  # a link or a FIFO where swarmctl's own files are: nothing is read through it
    if misplaced:
        return CheckResult(root, [Problem(path, what, "move it out of the results directory; swarmctl writes only "
                                          "its own files and folders there", "foreign") for path, what in misplaced],
                           {})
    try:
        manifest = store.manifest()
    except Damaged as exc:
        path = root / "manifest.json"
        parts = (line.removeprefix(f"{path}: ").partition("; ") for line in exc.lines)
        return CheckResult(root, [Problem(path, what, fix, "manifest") for what, _, fix in parts], {})
    if manifest is None:  # removed since it was seen above
        raise Refused(f"RESULTS_DIR: expected a results directory with manifest.json, got {root}")
    try:
        keys = store.plan_keys(manifest)
    except Damaged as exc:
        path = root / "plan.parquet"
        return CheckResult(root, [Problem(path, *line.removeprefix(f"{path}: ").partition("; ")[::2], "manifest")
                                  for line in exc.lines], {})
    report = inspect(store, manifest, keys)
    report.problems += [Problem(path, what, fix, "history") for path, what, fix in history_problems(root / HISTORY)]
    # a part and its run can be reported twice (a lost run listed per table): one line each
    problems = list({p.line(): p for p in report.problems}.values())
    failed = sum(1 for r in report.records.values() if r.status == FAILED)
    planned = len(keys)
    counts = {"planned": planned, "done": len(report.records) - failed, "failed": failed,
              "todo": planned - len(report.records),
              "datasets": sum(1 for name in DATASETS if (root / name / PART).is_file()),
              "checksums_match": report.checked}
    return CheckResult(root, problems, counts)


def read_dataset(root: Path, name: str, columns: list[str] | None = None) -> pa.Table | None:
    """The dataset ``name`` of a results directory, read from swarmctl's own file (never the folder,
    which may hold other files); None when the directory has no such dataset. Raises :class:`Refused`
    when ``root`` is not a results directory (no manifest.json, no runs/{PART}) and :class:`Damaged`
    when the manifest or the file is not what swarmctl wrote."""
    path = root / name / PART
    if not root.is_dir() or not (root / "manifest.json").exists() or not (root / "runs" / PART).is_file():
        crashed = (root / "manifest.json").is_file() and any((root / "parts").glob("*/records.jsonl"))
        hint = (f" (its runs have records in parts/ but were not compacted, as after a crash: run swarmctl compact "
                f"{root})") if crashed else ""
        raise Refused(f"RESULTS_DIR: expected a results directory with manifest.json and runs/{PART}, got {root}"
                      f"{hint}")
    ResultsDir(root).manifest()
    if not path.is_file():
        return None
    fix = f"run swarmctl check {root} for what to do"
    try:
        if Checksums.load(root).matches(f"{name}/{PART}") is False:
            raise Damaged([f"{path}: expected the SHA-256 that checksums.json records, got another; {fix}"])
        return pq.read_table(path, columns=columns)
    except ChecksumsError as exc:
        raise Damaged([f"{root / CHECKSUMS}: {exc}; {fix}"]) from None
    except (OSError, pa.ArrowException) as exc:
        raise Damaged([f"{path}: expected a Parquet file, got {type(exc).__name__}: {str(exc)[:80]}; {fix}"]) from None
