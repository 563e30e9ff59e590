"""The trajectories of a batch of runs, written while they run: frames go to one Parquet part in chunks.

A :class:`TrajectoryPart` is the batch's trajectories file; :meth:`TrajectoryPart.recorder` gives
each run a frame recorder (:class:`swarmctl.sim.frames.FrameRecorder`) that feeds it. At most
``chunk_rows`` rows are held in memory, and a run of a million agents never holds its path: a
batch whose frames fit is written as one row group at the end, run after run; one that does not
is written a row group per run at each flush, so that compaction reads each run's rows in order. The file is
written under a temporary dot-name and renamed into place by :meth:`TrajectoryPart.close`, like
every other file of a results directory; a batch that fails calls :meth:`TrajectoryPart.abort`
and leaves nothing.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from swarmctl.sim.frames import FrameRecorder

from .tables import TRAJECTORIES_SCHEMA, frames_table, parquet_options

#: Rows a batch buffers before row groups are written: about 100 MB of frames (200 MB with the
#: buffers' room to grow), shared by the batch's runs (a batch holds at most
#: ``batching.BATCH_AGENT_STEPS`` agent-steps, 20 million rows). A flush runs inside the loop, so a
#: batch of many small runs should rarely need one.
CHUNK_ROWS = 2_097_152


class _RunFrames(FrameRecorder):
    """One run's frames of every ``every``-th step (and the last), kept for its batch's part in arrays
    that grow by doubling (a frame is copied in, not kept as an object of its own)."""

    def __init__(self, part: TrajectoryPart, run_key: str, every: int):
        super().__init__(every)
        self.part, self.run_key = part, run_key
        self.count = 0
        self.steps = np.zeros(0, dtype=np.int64)
        self.positions = self.thrust = np.zeros((0, 0, 0))

    def emit(self, step: int, positions: np.ndarray, world_thrust: np.ndarray) -> None:
        if self.count == len(self.steps):
            size = max(16, 2 * self.count)
            self.steps = np.resize(self.steps, size)
            self.positions = _grown(self.positions, size, positions.shape)
            self.thrust = _grown(self.thrust, size, positions.shape)
        self.steps[self.count] = step
        self.positions[self.count] = positions
        self.thrust[self.count] = world_thrust
        self.count += 1
        self.part.added(self, len(positions))

    def taken(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The frames kept so far (steps, positions, thrusts); the buffer starts again."""
        k, self.count = self.count, 0
        return self.steps[:k].copy(), self.positions[:k].copy(), self.thrust[:k].copy()


def _grown(frames: np.ndarray, size: int, shape: tuple[int, ...]) -> np.ndarray:
    out = np.empty((size, *shape))
    if len(frames):  # the first buffer has no frames, and no shape to copy
        out[:len(frames)] = frames
    return out


class TrajectoryPart:
    """The trajectories part of one batch of runs, streamed to ``path``."""

    def __init__(self, path: str | Path, chunk_rows: int = CHUNK_ROWS):
        self.path = Path(path)
        self.chunk_rows = chunk_rows
        self._pending: dict[str, _RunFrames] = {}  # the runs with frames not written yet, in order
        self._rows = 0
        self._writer: pq.ParquetWriter | None = None
        self._tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")

    def recorder(self, run_key: str, every: int) -> FrameRecorder:
        return _RunFrames(self, run_key, every)

    def added(self, run: _RunFrames, rows: int) -> None:
        self._pending.setdefault(run.run_key, run)
        self._rows += rows
        if self._rows >= self.chunk_rows:
            self._flush(last=False)

    def _flush(self, last: bool) -> None:
        if not self._pending:
            return
        first = self._writer is None
        if self._writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(self._tmp, TRAJECTORIES_SCHEMA, **parquet_options(TRAJECTORIES_SCHEMA))
        tables = []
        for key, run in self._pending.items():
            steps, positions, thrust = run.taken()
            tables.append(frames_table([key], [(steps, np.arange(positions.shape[1]), positions, thrust)]))
        for table in [pa.concat_tables(tables)] if first and last else tables:
            self._writer.write_table(table, row_group_size=len(table))
        self._pending, self._rows = {}, 0

    def close(self) -> None:
        """Write what is left and move the file into place."""
        self._flush(last=True)
        if self._writer is None:  # no frame at all: an empty, valid table
            pq.write_table(TRAJECTORIES_SCHEMA.empty_table(), self._tmp, **parquet_options(TRAJECTORIES_SCHEMA))
        else:
            self._writer.close()
            self._writer = None
        with open(self._tmp, "rb") as handle:
            os.fsync(handle.fileno())
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        """Drop the partial file of a batch that failed."""
        if self._writer is not None:
            with contextlib.suppress(Exception):
                self._writer.close()
            self._writer = None
        self._pending = {}
        self._tmp.unlink(missing_ok=True)
