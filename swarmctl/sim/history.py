"""What the loop keeps of every step: per run its time, objective, step duration and orientation
(O(1) each), and with ``frames`` its positions and thrusts, for the runs still going at that step.

A single run keeps its rows as they come; a batch keeps each step's rows of the runs still going
(``active``, ascending) and sorts them out by run at the end, so a step costs a few appends
whatever the number of runs.
"""

from __future__ import annotations

import numpy as np

#: The per-step columns; ``FRAMES`` are kept only when asked.
SCALARS = ("time", "objective", "duration")
FRAMES = ("positions", "thrust")


class History:
    """The rows of every step of the runs ``active`` then; ``batched`` rows carry a leading run axis."""

    def __init__(self, batched: bool, frames: bool):
        self.batched, self.frames = batched, frames
        self.active: list[np.ndarray] = []
        self.columns: dict[str, list] = {key: [] for key in SCALARS + ("orientation",) + (FRAMES if frames else ())}
        self._time, self._objective, self._duration, self._orientation = (self.columns[key] for key in (
            *SCALARS, "orientation"))

    def add(self, active: np.ndarray, time, objective, duration, orientation, positions, thrust) -> None:
        """The rows of one step (the positions and thrusts are kept with ``frames`` only)."""
        self.active.append(active)
        self._time.append(time)
        self._objective.append(objective)
        self._duration.append(duration)
        self._orientation.append(orientation)
        if self.frames:
            self.columns["positions"].append(positions)
            self.columns["thrust"].append(thrust)

    def objective_at(self, step: int, active: np.ndarray):
        """The objective at ``step`` of the runs ``active`` (all of them were going then)."""
        values = self.columns["objective"][step]
        if len(self.active[step]) == len(active):  # runs only leave: the same runs
            return values
        return values[np.searchsorted(self.active[step], active)]

    def runs(self, ends: np.ndarray) -> list[dict[str, np.ndarray]]:
        """Each run's arrays, rows 0 to ``ends[b]``; the history is empty afterwards."""
        columns, self.columns = self.columns, {}
        if not self.batched:
            return [{key: np.array(values) if key in SCALARS else np.stack(values) for key, values in columns.items()}]
        sizes = np.array([len(a) for a in self.active])
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        stacked = {key: np.concatenate(values) for key, values in columns.items()}
        out = []
        for b, end in enumerate(ends):
            steps = np.arange(end + 1)
            # Runs leave the ascending active set for good, so run b's row at step k is behind
            # those of the runs c < b that were still going, i.e. whose last step is >= k.
            gone = np.searchsorted(np.sort(ends[:b]), steps, side="left")
            rows = offsets[steps] + b - gone
            out.append({key: values[rows] for key, values in stacked.items()})
        return out
