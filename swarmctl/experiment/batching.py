"""Monte Carlo repetitions advanced together (``swarmctl.sim.loop.simulate_runs``), chosen by the runner.

The repetitions of one grid point and variant share their spec and differ only in their
seeded streams, so they run as one batch ``(B, n, d)``, whatever the controller, which gives
each run exactly the numbers it gives alone (``docs/batching.md``). The runner groups them
here: :func:`batches` splits a plan's tasks into groups (at most one per worker, and small
enough for the frames their recorders hold at once), and :func:`run_batch` is what a worker
executes for a group, of one run or more. Runs that are not one batch (``NotBatchable``) run
one by one; any other failure of a batch fails its runs, each with the traceback.
"""

from __future__ import annotations

from collections.abc import Sequence

from .sweep import RunTask

#: The runs of a batch stream their frames side by side, each recorder holding up to a chunk of
#: rows: at most this many agent-steps in one batch (``B x (max_steps + 1) x n``, about 50 bytes each).
BATCH_AGENT_STEPS = 20_000_000


def batches(tasks: Sequence[RunTask], workers: int = 1) -> list[list[RunTask]]:
    """The tasks in groups that one worker runs together, in plan order of their first task.

    Tasks of the same variant and grid point form a group (their specs are equal), split
    into ``workers`` parts so that every worker gets a share, and further so that a part
    holds at most :data:`BATCH_AGENT_STEPS`. Groups of one run alone.
    """
    groups: dict[tuple, list[RunTask]] = {}
    for task in tasks:
        groups.setdefault((task.variant, task.grid_index), []).append(task)
    out: list[list[RunTask]] = []
    for group in groups.values():
        spec = group[0].spec
        per_run = (spec.controller.max_steps + 1) * spec.swarm.n
        parts = max(workers, 1, -(-len(group) * per_run // BATCH_AGENT_STEPS))
        size = -(-len(group) // min(parts, len(group)))  # parts of equal size
        out.extend(group[i:i + size] for i in range(0, len(group), size))
    return out
