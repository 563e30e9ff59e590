"""What the loop keeps of every step: per run its time, objective, step duration and orientation
(O(1) each), and with ``frames`` its positions and thrusts, for the runs still going at that step.

A single run keeps its rows as they come; a batch keeps each step's rows of the runs still going
(``active``, ascending) and sorts them out by run at the end, so a step costs a few appends
whatever the number of runs.
"""

from __future__ import annotations

import numpy as np

#: The per-step columns, after the runs going: ``FRAMES`` are kept only when asked.
SCALARS = ("time", "objective", "duration")
COLUMNS = (*SCALARS, "orientation", "positions", "thrust")


class History:
    """The rows of every step of the runs ``active`` then; ``batched`` rows carry a leading run axis."""

    def __init__(self, batched: bool, frames: bool):
        self.batched, self.frames = batched, frames
        self.rows: list[tuple] = []  # per step: (active, time, objective, duration, orientation[, positions, thrust])

    def add(self, active: np.ndarray, state, objective, duration) -> None:
        """The rows of the state after one step (its positions and thrusts with ``frames`` only)."""
        self.rows.append((active, state.time, objective, duration, state.orientation, state.positions, state.thrust)
                         if self.frames else (active, state.time, objective, duration, state.orientation))

    def objective_at(self, step: int, active: np.ndarray):
        """The objective at ``step`` of the runs ``active`` (all of them were going then)."""
        then, _, values = self.rows[step][:3]
        if len(then) == len(active):  # runs only leave: the same runs
            return values
        return values[np.searchsorted(then, active)]

    def runs(self, ends: np.ndarray) -> list[dict[str, np.ndarray]]:
        """Each run's arrays, rows 0 to ``ends[b]``; the history is empty afterwards."""
        rows, self.rows = self.rows, []
        actives, *values = zip(*rows, strict=True)
        columns = dict(zip(COLUMNS, values, strict=False))  # without the frames when they are not kept
        if not self.batched:
            return [{key: np.array(v) if key in SCALARS else np.stack(v) for key, v in columns.items()}]
        sizes = np.array([len(a) for a in actives])
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        stacked = {key: np.concatenate(v) for key, v in columns.items()}
        out = []
        for b, end in enumerate(ends):
            steps = np.arange(end + 1)
            # Runs leave the ascending active set for good, so run b's row at step k is behind
            # those of the runs c < b that were still going, i.e. whose last step is >= k.
            gone = np.searchsorted(np.sort(ends[:b]), steps, side="left")
            rows_b = offsets[steps] + b - gone
            out.append({key: v[rows_b] for key, v in stacked.items()})
        return out
