"""The trajectories of a run, written while it runs: frames go to Parquet in chunks.

A :class:`TrajectoryWriter` is a frame recorder (:class:`swarmctl.sim.frames.FrameRecorder`)
that keeps at most ``chunk_rows`` rows in memory and appends them to the run's part
file as one row group at a time, so a run of a million agents never holds its path.
The file is written under a temporary dot-name and renamed into place by
:meth:`TrajectoryWriter.close`, like every other file of a results directory; a run
that fails calls :meth:`TrajectoryWriter.abort` and leaves nothing.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from swarmctl.sim.frames import FrameRecorder

from .tables import TRAJECTORIES_SCHEMA, frames_table, parquet_options

#: Rows buffered before a row group is written (about 15 MB of frames).
CHUNK_ROWS = 262_144


class TrajectoryWriter(FrameRecorder):
    """Stream the frames of every ``every``-th step (and the last) of one run to ``path``."""

    def __init__(self, path: str | Path, run_key: str, n_agents: int, every: int = 1,
                 chunk_rows: int = CHUNK_ROWS):
        super().__init__(every)
        self.path = Path(path)
        self.run_key = run_key
        self.n_agents = n_agents
        self.chunk_rows = chunk_rows
        self._pending: list[tuple[int, np.ndarray, np.ndarray]] = []
        self._rows = 0
        self._writer: pq.ParquetWriter | None = None
        self._tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")

    def emit(self, step: int, positions: np.ndarray, world_thrust: np.ndarray) -> None:
        self._pending.append((step, positions, world_thrust))
        self._rows += len(positions)
        if self._rows >= self.chunk_rows:
            self._flush()

    def _flush(self) -> None:
        if not self._pending:
            return
        steps = np.array([step for step, _, _ in self._pending], dtype=np.int64)
        table = frames_table(self.run_key, steps, np.arange(self.n_agents),
                             np.stack([p for _, p, _ in self._pending]), np.stack([w for _, _, w in self._pending]))
        if self._writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(self._tmp, TRAJECTORIES_SCHEMA,
                                            **parquet_options(TRAJECTORIES_SCHEMA))
        self._writer.write_table(table, row_group_size=len(table))  # one row group per chunk
        self._pending, self._rows = [], 0

    def close(self) -> None:
        """Write what is left and move the file into place."""
        self._flush()
        if self._writer is None:  # no frame at all: an empty, valid table
            pq.write_table(TRAJECTORIES_SCHEMA.empty_table(), self._tmp, **parquet_options(TRAJECTORIES_SCHEMA))
        else:
            self._writer.close()
            self._writer = None
        with open(self._tmp, "rb") as handle:
            os.fsync(handle.fileno())
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        """Drop the partial file of a run that failed."""
        if self._writer is not None:
            with contextlib.suppress(Exception):
                self._writer.close()
            self._writer = None
        self._tmp.unlink(missing_ok=True)
