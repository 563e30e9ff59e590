"""The closed loop: runs of a controller on the exact model, one or a batch, their stop rules and results.

No I/O happens here (``docs/architecture.md``).
"""

from swarmctl.sim.loop import RunResult, simulate, simulate_runs
from swarmctl.sim.runs import NotBatchable, RunInputs
from swarmctl.sim.stop import StopRule

__all__ = ["NotBatchable", "RunInputs", "RunResult", "StopRule", "simulate", "simulate_runs"]
