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
from swarmctl.io.checksums import Checksums, ChecksumsError, sha256_of
from swarmctl.io.digest import no_rows, run_digests
from swarmctl.io.manifest import HISTORY, history_problems
from swarmctl.io.records import RUNS_SCHEMA, RowsDigest, RunRecord
from swarmctl.io.store import DATASETS, PART, RECORDS, SCHEMAS, TABLES, Committed, Damaged, Refused, ResultsDir
from swarmctl.io.tables import METRICS
from swarmctl.sim.stop import FAILED


@dataclass
class Problem:
    """One thing wrong: where, what (``expected ..., got ...``), what to do; ``kind`` groups them, and
    ``repair`` is what ``swarmctl run`` does about it (None: nothing to say, its compaction rebuilds it)."""

    path: Path
    what: str
    fix: str
    kind: str  # manifest | foreign | checksums | record | stray | dataset | lost | orphan | parts
    repair: str | None = None

    def line(self) -> str:
        return f"{self.path}: {self.what}; {self.fix}"


#: Problems that ``swarmctl compact`` cannot repair: rows it would lose or runs it cannot compute.
BLOCKING = ("record", "lost", "orphan")
RECOMPUTED = "the run is computed again"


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
    def blocking(self) -> list[str]:
        """The lines that stop ``swarmctl compact`` (empty: it may compact), the damaged datasets with them."""
        if not (self.lost or self.of(*BLOCKING)):
            return []
        return list(dict.fromkeys(p.line() for p in self.of("stray", *BLOCKING, "dataset")))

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


def _dataset(report: Report, root: Path, name: str, sums: Checksums | None, hint: str, compact: str):
    """The runs of the dataset ``name``: for the runs table its run keys in order, for the others each run's
    ``(rows, digest)`` (``swarmctl.io.digest``); None when it has no file or the file is damaged. A file
    without a checksum (``sums`` None: checksums.json is gone or unreadable) is still read: its rows are
    compared with their records."""
    path = root / name / PART
    if not path.is_file():
        return None
    fix = f"{hint} to recompute the runs it held (or --force to start over)"
    try:
        match = None if sums is None else sums.matches(f"{name}/{PART}")
        if match is False:
            raise ValueError("expected the SHA-256 that checksums.json records, got another (damaged or "
                             "changed after compaction)")
        if match is None and sums is not None:
            report.problems.append(Problem(path, f"expected its SHA-256 in {CHECKSUMS}, got none", f"{compact} "
                                           "to rewrite it (its rows are checked against their records)",
                                           "checksums", "its checksum is rewritten by this compaction"))
        source = pq.ParquetFile(path)
        problem = _schema_problem(name, source.schema_arrow)
        if problem:
            raise ValueError(problem)
        rows = source.read(columns=["run_key"])["run_key"].to_pylist() if name == "runs" else \
            run_digests(path, SCHEMAS[name])
    except (OSError, pa.ArrowException) as exc:
        report.problems.append(Problem(path, f"expected a Parquet file, got {type(exc).__name__}: "
                                             f"{str(exc)[:80]}", fix, "dataset", "not read: the datasets are rebuilt"))
    except ValueError as exc:
        report.problems.append(Problem(path, str(exc), fix, "dataset", "not read: the datasets are rebuilt"))
    else:
        report.checked += bool(match)
        return rows
    report.untrusted.add(name)
    return None


def _part_ok(path: Path, name: str) -> str | None:
    try:
        return _schema_problem(name, pq.ParquetFile(path).schema_arrow)
    except (OSError, pa.ArrowException) as exc:
        return f"expected a Parquet part, got {type(exc).__name__}: {str(exc)[:80]}"


def _checksums(report: Report, root: Path, compact: str) -> Checksums | None:
    """The directory's checksums; None (and a problem) when checksums.json is unreadable, or gone while
    dataset files exist (compaction writes one for each)."""
    fix = f"{compact} to rewrite it from the datasets whose rows match their records"
    repair = "rewritten by this compaction from the datasets whose rows match their records"
    try:
        sums = Checksums.load(root)
    except ChecksumsError as exc:
        report.problems.append(Problem(root / CHECKSUMS, str(exc), fix, "checksums", repair))
        return None
    present = [name for name in DATASETS if (root / name / PART).is_file()]
    if present and not sums.path.is_file():
        report.problems.append(Problem(root / CHECKSUMS, f"expected the checksums of the {len(present)} dataset "
                                       "files, got no file", fix, "checksums", repair))
        return None
    return sums


def _records(report: Report, store: ResultsDir, hint: str) -> None:
    """Damaged record lines: the plan's runs they name are lost (computed again); any other line is stray."""
    planned = report.planned
    for (path, problem), (_, number, key) in zip(report.committed.problems, report.committed.damaged, strict=True):
        if key in planned:
            report.problems.append(Problem(path, problem, f"{hint} to recompute its run (the line is then dropped)",
                                           "record", RECOMPUTED + " (and the line dropped)"))
            report.lost.add(key)
            continue
        if number == 0:  # an unreadable records file
            report.problems.append(Problem(path, problem, f"restore {path} or move the folder {path.parent} out of "
                                           f"the results directory, then {hint}", "stray", "left as it is"))
            continue
        named = f"run {key}: not a run of this plan" if key else "it names no run"
        report.problems.append(Problem(path, f"{problem} ({named})", f"move line {number} out of "
                                       f"{path} (or the folder {path.parent} out of the results directory if it holds "
                                       "no other run); no swarmctl command computes it", "stray",
                                       "not a run of this plan: left as it is (swarmctl check says what to do)"))


def _rows_problem(expected: RowsDigest | None, got: tuple[int, str], name: str, key: str) -> str | None:
    if expected is None:
        return f"expected run {key}'s record to hold the count and digest of its {name} rows, got none"
    if (expected.rows, expected.sha256) == got:
        return None
    if expected.rows != got[0]:
        return f"expected the {expected.rows} {name} rows of run {key} (its record), got {got[0]}"
    return f"expected the {name} rows of run {key} with the digest its record holds, got other values"


def _recordings(report: Report, store: ResultsDir, hint: str) -> None:
    """Each done run's recording is the file its record describes (size, then SHA-256)."""
    for key, record in report.records.items():
        if not record.recorded:
            continue
        path = store.recordings / f"{key}.rrd"
        expected = record.recording_file
        if not path.is_file() or path.is_symlink():
            what = "expected the run's recording, got no file"
        elif expected is None:
            what = "expected the record to hold the recording's SHA-256, got none"
        elif (path.stat().st_size, sha256_of(path)) != (expected.bytes, expected.sha256):
            what = f"expected the recording its record describes ({expected.bytes} bytes), got another (damaged)"
        else:
            continue
        report.problems.append(Problem(path, what, f"{hint} to record the run again", "lost", RECOMPUTED))
        report.lost.add(key)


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
    sums = _checksums(report, root, compact)
    _records(report, store, hint)
    for key in keys:
        record = committed.records.get(key)
        if record is not None and record.spec_hash != manifest["spec_hash"]:
            path = store.parts / committed.batch_of[key] / RECORDS
            report.problems.append(Problem(path, f"expected spec_hash {manifest['spec_hash']} (the manifest's) for run "
                                           f"{key}, got {record.spec_hash}", f"{hint} to recompute the run", "record",
                                           RECOMPUTED))
            report.lost.add(key)
    found = {name: _dataset(report, root, name, sums, hint, compact) for name in DATASETS}
    runs = found["runs"]
    expected = [k for k in keys if k in committed.records and k not in report.lost]
    if runs is not None and runs != expected and not report.lost:
        report.problems.append(Problem(root / "runs" / PART, f"expected the {len(expected)} runs of the plan that "
                                       f"have records, got {len(runs)} rows", compact, "parts"))
    if runs is None and "runs" not in report.untrusted and expected:
        report.problems.append(Problem(root / "runs" / PART, f"expected the runs table of the {len(expected)} runs "
                                       "that have records, got no file", compact, "parts"))
    _orphans(report, store, found, hint)
    held: dict[str, dict[str, tuple[int, str]]] = {name: rows for name, rows in found.items()
                                                    if rows is not None and name != "runs"}
    in_parts: dict[tuple[str, str], dict[str, tuple[int, str]] | None] = {}  # (batch, dataset) -> its runs' rows

    def part_rows(batch: str, name: str) -> dict[str, tuple[int, str]] | None:
        if (batch, name) not in in_parts:
            part = store.parts / batch / f"{name}.parquet"
            if not part.is_file():
                in_parts[batch, name] = None
                return None
            problem = _part_ok(part, name)
            if problem is None:
                try:
                    in_parts[batch, name] = run_digests(part, SCHEMAS[name])
                except (OSError, pa.ArrowException) as exc:
                    problem = f"expected a Parquet part, got {type(exc).__name__}: {str(exc)[:80]}"
            if problem:
                in_parts[batch, name] = {}
                report.problems.append(Problem(part, problem, f"{hint} to recompute its runs", "record", RECOMPUTED))
            else:
                report.problems.append(Problem(part, f"expected it compacted into {name}/, got a batch's part",
                                               compact, "parts"))
        return in_parts[batch, name]

    for key in expected:
        record = committed.records[key]
        if record.status == FAILED:
            continue
        for name in [t for t in TABLES if t != "trajectories" or record.trajectory_every is not None]:
            own = part_rows(committed.batch_of[key], name)
            problem = None
            if own is not None and key in own:
                where, got = store.parts / committed.batch_of[key] / f"{name}.parquet", own[key]
            elif name in report.untrusted or name not in held:
                where = root / name / PART if (root / name / PART).is_file() else root / name
                problem = f"expected the {name} rows of run {key} (recorded {record.status}), got none"
            else:
                where, got = root / name / PART, held[name].get(key) or no_rows(SCHEMAS[name])
            problem = problem or _rows_problem(record.rows.get(name), got, name, key)
            if problem:
                report.problems.append(Problem(where, problem, f"{hint} to recompute it", "lost", RECOMPUTED))
                report.lost.add(key)
    _recordings(report, store, hint)
    committed.untrusted = set(report.untrusted)  # what compaction must not read
    return report


def _orphans(report: Report, store: ResultsDir, found: dict, hint: str) -> None:
    """Runs a dataset holds that have no record: compaction cannot recompute them, so it must not drop them."""
    for name, rows in found.items():
        if rows is None:
            continue
        damaged = {key for _, _, key in report.committed.damaged}  # reported with their record
        orphans = [key for key in dict.fromkeys(rows) if key not in report.committed.records and key not in damaged]
        if not orphans:
            continue
        ours = sum(1 for key in orphans if key in report.planned)
        repair = RECOMPUTED if ours == len(orphans) else \
            f"{ours} runs of the plan are computed again, the rows of the {len(orphans) - ours} others are dropped"
        report.problems.append(Problem(
            store.path / name / PART, f"expected a record in {store.parts} for each run it holds, got none for "
            f"{len(orphans)} of them (run {orphans[0]}{', ...' if len(orphans) > 1 else ''})",
            f"restore {store.parts} from a backup (swarmctl compact refuses to drop these rows), or {hint} to compute "
            "them again", "orphan", repair))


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
    which may hold other files); None when the directory never had one (``checksums.json`` does not list it).
    Raises :class:`Refused`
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
    fix = f"run swarmctl check {root} for what to do"
    try:
        sums = Checksums.load(root)
    except ChecksumsError as exc:
        raise Damaged([f"{root / CHECKSUMS}: {exc}; {fix}"]) from None
    if not sums.path.is_file():
        raise Damaged([f"{root / CHECKSUMS}: expected the checksums of the datasets, got no file; {fix}"])
    if not path.is_file():
        if sums.has(f"{name}/{PART}") or path.is_symlink() or path.parent.is_symlink():
            raise Damaged([f"{path}: expected the dataset that {CHECKSUMS} lists, got no file; {fix}"])
        return None  # never written (a run without trajectories)
    try:
        match = sums.matches(f"{name}/{PART}")
        if not match:
            got = "none" if match is None else "another"
            raise Damaged([f"{path}: expected the SHA-256 that {CHECKSUMS} records, got {got}; {fix}"])
        return pq.read_table(path, columns=columns)
    except (OSError, pa.ArrowException) as exc:
        raise Damaged([f"{path}: expected a Parquet file, got {type(exc).__name__}: {str(exc)[:80]}; {fix}"]) from None
