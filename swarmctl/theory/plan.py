"""One plan value object for every open-loop planner: orientations held for durations.

The LP (eq. 27), the closed-form minimum time and the SDP all produce a
:class:`SegmentPlan`; ``swarmctl.control.playback`` plays one back. Final positions
depend on a plan only through its integrated rotation ``S = sum_k t_k R_k``
(``docs/reachability.md``), so the order of the segments changes the path only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmctl.core.commands import Command, Rotate, Translate, apply
from swarmctl.core.swarm import SwarmState


@dataclass(frozen=True, eq=False)
class SegmentPlan:
    """Absolute orientations ``rotations`` ``(k, 3, 3)``, each held for ``durations[k]`` ``(k,)``.

    ``integrated_rotation = sum_k t_k R_k``; ``total_time = sum_k t_k``.
    """

    rotations: np.ndarray
    durations: np.ndarray

    @property
    def segments(self) -> int:
        return len(self.durations)

    @property
    def total_time(self) -> float:
        return float(np.sum(self.durations))

    @property
    def integrated_rotation(self) -> np.ndarray:
        return np.einsum("k,kab->ab", self.durations, self.rotations) if self.segments else np.zeros((3, 3))

    def commands(self, orientation: np.ndarray, k: int) -> list[Command]:
        """Segment ``k`` from the current ``orientation``: the body-frame rotation that lands on
        ``rotations[k]`` (``R_now (R_now^T R_k) = R_k``), then the translation."""
        return [Rotate(orientation.T @ self.rotations[k]), Translate(float(self.durations[k]))]

    def longest_first(self) -> SegmentPlan:
        """The same segments by decreasing duration (ties in their order): same end, other path."""
        order = np.argsort(-self.durations, kind="stable")
        return SegmentPlan(self.rotations[order], self.durations[order])

    def final_state(self, state: SwarmState) -> SwarmState:
        """The state after every segment from ``state``, integrated exactly (no disturbances)."""
        for k in range(self.segments):
            state = apply(state, self.commands(state.orientation, k))
        return state


EMPTY_PLAN = SegmentPlan(np.zeros((0, 3, 3)), np.zeros(0))
