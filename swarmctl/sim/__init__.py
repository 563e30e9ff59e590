"""The closed loop: one run of a controller on the exact model, its stop rules and its result.

No I/O happens here (``docs/architecture.md``).
"""

from swarmctl.sim.loop import RunResult, simulate
from swarmctl.sim.stop import StopRule

__all__ = ["RunResult", "StopRule", "simulate"]
