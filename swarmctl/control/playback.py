"""Playing an open-loop plan back, one segment per control step.

Every open-loop planner (the LP, the minimum-time planner) solves once at reset and
hands a :class:`~swarmctl.theory.plan.SegmentPlan` to :class:`PlanPlayback`, which
turns segment k into the body-frame rotation that lands on its absolute orientation
and the translation for its duration.
"""

from __future__ import annotations

from typing import ClassVar

from swarmctl.core.commands import Command
from swarmctl.core.goals import Goal
from swarmctl.core.swarm import SwarmState
from swarmctl.theory.plan import EMPTY_PLAN, SegmentPlan

from .base import Controller


class PlanPlayback(Controller):
    """Plays ``self.plan`` back; subclasses set it in :meth:`reset` (and call :meth:`start`).

    Used as is, ``PlanPlayback().start(plan)`` replays a given plan (e.g. to simulate a
    plan from the theory layer).
    """

    name: ClassVar[str] = "playback"
    open_loop: ClassVar[bool] = True
    dims: ClassVar[tuple[int, ...]] = (3,)
    title: ClassVar[str] = "plan playback"
    dims_reason: ClassVar[str] = "it plays 3D rotations back"
    plan: SegmentPlan = EMPTY_PLAN
    _next = 0

    def start(self, plan: SegmentPlan) -> PlanPlayback:
        """Play ``plan`` from its first segment."""
        self.plan, self._next = plan, 0
        return self

    def reset(self, state: SwarmState, goal: Goal, rng) -> None:
        self.check(state, goal)
        self.start(self.plan)

    def __call__(self, state: SwarmState, goal: Goal) -> list[Command]:
        if self._next >= self.plan.segments:
            return []
        self._next += 1
        return self.plan.commands(state.orientation, self._next - 1)
