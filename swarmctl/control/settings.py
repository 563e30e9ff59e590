"""The spec section every controller shares: when its run stops.

Each controller's own settings model (in its module) extends :class:`ControllerSettings`
with a ``kind`` literal and its options; the spec's ``controller`` section is the union of
the registered ones (:mod:`swarmctl.control.registry`).
"""

from __future__ import annotations

from typing import TypeAlias

from pydantic import Field

from swarmctl.core.strict import StrictModel

#: (key in the controller section, name of the ``limits`` key that bounds it, the count, and how
#: it is counted when it is not the key's value alone).
Count: TypeAlias = tuple[str, str, int] | tuple[str, str, int, str]


class ControllerSettings(StrictModel):
    """Stop rules, common to every controller kind."""

    tol: float = Field(1e-6, ge=0, description="converged when the objective is <= tol")
    max_steps: int = Field(10000, ge=1, description="stop after this many control steps")
    max_time: float | None = Field(None, gt=0, description="stop when the actuation time reaches this")
    stall_steps: int = Field(50, ge=1, description="stalled when the objective fell by less than "
                             "stall_rtol (relative) over this many steps")
    stall_rtol: float = Field(1e-9, ge=0)

    def counts(self) -> list[Count]:
        """The counts of work these settings ask for, each bounded by a ``limits`` key before
        anything runs (docs/limits.md): (key, limit, count[, how]). A kind with counts of its own
        (candidate rotations, planned steps) adds them to these."""
        return [("max_steps", "steps", self.max_steps), ("stall_steps", "steps", self.stall_steps)]
