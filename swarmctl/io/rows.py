"""Where each run's rows are in a Parquet file, and copying them run by run into a new one.

Compaction (``swarmctl.io.store.ResultsDir.compact``) streams every dataset through
:func:`copy_runs`: the rows of each run, in the order asked, from the file that holds them, a row
group at a time, so that memory stays at a few row groups whatever the size of the study.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .disk import full, is_full
from .tables import parquet_options


def group_keys(source: pq.ParquetFile) -> list[dict[str, int]]:
    """Rows per run key of each row group of a Parquet file, in file order: from the group's
    statistics when it holds one run, else by reading its ``run_key`` column."""
    column = source.schema_arrow.get_field_index("run_key")
    groups: list[dict[str, int]] = []
    for index in range(source.num_row_groups):
        group = source.metadata.row_group(index)
        stats = group.column(column).statistics if column >= 0 else None
        if stats is not None and stats.has_min_max and stats.min == stats.max and group.num_rows:
            groups.append({stats.min.decode() if isinstance(stats.min, bytes) else stats.min: group.num_rows})
            continue
        counts = source.read_row_group(index, columns=["run_key"])["run_key"].value_counts().to_pylist()
        groups.append({item["values"]: item["counts"] for item in counts})
    return groups


def key_counts(source: pq.ParquetFile) -> dict[str, int]:
    """Rows per run key of a Parquet file, in file order."""
    counts: Counter[str] = Counter()
    for group in group_keys(source):
        counts.update(group)
    return dict(counts)


#: Rows gathered before the compacted file gets a row group: small runs share one.
GROUP_ROWS = 131_072


def segments(source: pq.ParquetFile) -> dict[str, list[tuple[int, int, int]]]:
    """Where each run's rows are in a Parquet file: ``(row group, offset, length)`` of each stretch of
    its rows, in file order (a row group holds one run's rows, or stretches of several runs)."""
    found: dict[str, list[tuple[int, int, int]]] = {}
    for group, held in enumerate(group_keys(source)):
        if not held:  # an empty row group (a part of runs that kept no rows)
            continue
        if len(held) == 1:
            ((key, count),) = held.items()
            found.setdefault(key, []).append((group, 0, count))
            continue
        for key, start, length in stretches(source.read_row_group(group, columns=["run_key"])["run_key"]):
            found.setdefault(key, []).append((group, start, length))
    return found


def stretches(keys: pa.ChunkedArray | pa.Array) -> list[tuple[str, int, int]]:
    """``(run key, offset, length)`` of each stretch of consecutive rows of one run, in row order."""
    encoded = (keys.combine_chunks() if isinstance(keys, pa.ChunkedArray) else keys).dictionary_encode()
    codes = encoded.indices.to_numpy(zero_copy_only=False)
    if not len(codes):
        return []
    starts = np.flatnonzero(np.diff(codes, prepend=-1))
    ends = np.append(starts[1:], len(codes))
    names = encoded.dictionary.to_pylist()
    return [(names[codes[start]], int(start), int(end - start)) for start, end in zip(starts, ends, strict=True)]


def copy_runs(tmp: Path, schema: pa.Schema, sources: list[tuple[Path, list[str]]], fix: str,
              damaged: Callable[[list[str]], Exception]) -> dict[str, int]:
    """Write to ``tmp`` the rows of each source's runs, run after run in the order given, each
    run's rows in its file's order, in row groups of :data:`GROUP_ROWS` (the same rows give the
    same file, however they were batched); the rows written per run. A source that cannot be
    read raises ``damaged([line])``, the line saying what to do (``fix``)."""
    counts: Counter[str] = Counter()
    pending: list[pa.Table] = []
    held = 0
    files: dict[Path, tuple[pq.ParquetFile, dict[str, list[tuple[int, int, int]]]]] = {}
    last: tuple[Path, int, pa.Table] | None = None  # the row group read last: runs share one
    with pq.ParquetWriter(tmp, schema, **parquet_options(schema)) as writer:
        for path, keys in sources:
            try:
                if path not in files:
                    source = pq.ParquetFile(path)
                    files[path] = source, segments(source)
                source, where = files[path]
                for key in keys:
                    for group, offset, length in where.get(key, ()):
                        if last is None or last[:2] != (path, group):
                            last = (path, group, source.read_row_group(group).cast(schema))
                        pending.append(last[2].slice(offset, length))
                        held += length
                        counts[key] += length
                    while held >= GROUP_ROWS:
                        rows = pa.concat_tables(pending)
                        writer.write_table(rows.slice(0, GROUP_ROWS))
                        pending, held = [rows.slice(GROUP_ROWS)], held - GROUP_ROWS
            except (OSError, pa.ArrowException) as exc:
                if is_full(exc):  # the new file could not be written: no source is damaged
                    raise full(tmp, exc) from None
                raise damaged([f"{path}: expected a Parquet file of {len(keys)} runs, got {type(exc).__name__}: "
                               f"{str(exc)[:80]}; {fix}"]) from None
        if held:
            writer.write_table(pa.concat_tables(pending))
    return dict(counts)
