"""Open-loop LP planning time (eq. 27, ``TimeLP``) for N candidate rotations, three agents.

Each repeat measures, back to back, a first solve (a fresh ``TimeLP``: the cvxpy problem
built and compiled, then solved) and a repeated solve on the same ``TimeLP`` (new
candidates, only the parameters' values change), as ``lp`` and ``lp_select`` reuse one
problem per shape. cvxpy's import is paid before timing. The problem is the first run of
``experiments/lp.yaml`` (points goal, positive-octant thrusts).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from swarmctl.core.goals import Goal
from swarmctl.core.rotation_sampling import sample_rotations
from swarmctl.experiment.build import build
from swarmctl.theory.lp import TimeLP

from .paths import variant
from .table import Row
from .timing import Measure, clock, paired

SIZES = (200, 5000)
QUICK_SIZES = (50,)


def _solve(goal: Goal, x: np.ndarray, V: np.ndarray, count: int, rng: np.random.Generator, statuses: set[str],
           reused: TimeLP | None) -> Measure:
    """A timed solve of fresh candidates on ``reused`` (only the parameters' values change),
    or on a new ``TimeLP`` (built, compiled and solved) when ``reused`` is None."""
    def measure() -> float:
        candidates = sample_rotations("euler-xyx", count, rng)
        lp = reused or TimeLP(goal.rows, count)
        return clock(lambda: statuses.add(lp.solve_goal(goal, x, V, candidates).status))

    return measure


def run(quick: bool, progress: Callable[[str], None]) -> list[Row]:
    import cvxpy  # noqa: F401 - a one-off of about 2 s per process (the startup benchmark has it)

    problem = build(variant("lp.yaml", "euler_xyx"))
    goal, x, V = problem.goal, problem.state.positions, problem.state.thrust
    rng = np.random.default_rng(0)
    TimeLP(goal.rows, 30).solve_goal(goal, x, V, sample_rotations("euler-xyx", 30, rng))  # solver first use
    rows = []
    for count in QUICK_SIZES if quick else SIZES:
        repeats = 1 if quick else 5
        progress(f"lp N={count}: {repeats} repeats")
        reused = TimeLP(goal.rows, count)
        reused.solve_goal(goal, x, V, sample_rotations("euler-xyx", count, rng))  # compiled before timing
        statuses: set[str] = set()
        timed = paired(_solve(goal, x, V, count, rng, statuses, None), _solve(goal, x, V, count, rng, statuses, reused),
                       repeats)
        rows.append(Row("lp", f"N={count}: first solve (build + compile)", "ms", timed.median() * 1e3,
                        timed.reference_median() * 1e3, "repeated solve", timed.ratio(), timed.repeats,
                        f"3 agents, {goal.rows} equations, euler-xyx candidates; LP status "
                        f"{', '.join(sorted(statuses))}"))
    return rows
