"""What the sections of a spec must agree on, checked on the raw data and again on the model: explicit
rows against ``swarm.n`` and ``swarm.dim``, coordinates and thrust lengths within what the run can
compute (docs/limits.md), agent indices and axes of the goal and the controller within the swarm.
Rows are checked with numpy: they may be a million."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from swarmctl.control import registry
from swarmctl.core.errors import SwarmctlError

#: Coordinates (positions, goal targets, samplers' scales and ends) within this magnitude: the
#: objective squares differences and sums them over agents, which stays finite (docs/limits.md).
COORDINATE_BOUND = 1e150

#: Thrust lengths the engine can take: |v|^2 must be a normal float (docs/limits.md), else
#: the norm underflows to 0 (a "zero" thrust) or overflows to inf (a zero direction).
THRUST_RANGE = (1e-150, 1e150)

AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


def _thrust_length(row: list) -> float | None:
    """|row| without overflow or underflow (math.hypot scales), or None for a row of non-numbers."""
    if not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in row):
        return None
    try:
        return math.hypot(*(float(c) for c in row))
    except OverflowError:  # an int beyond float range
        return math.inf


def _far_row(rows: list) -> int | None:
    """The first row with a coordinate beyond COORDINATE_BOUND (numpy: rows may be a million)."""
    try:
        array = np.asarray(rows, dtype=float)
    except (ValueError, TypeError, OverflowError):  # ragged rows or non-numbers: reported elsewhere
        return None
    if array.ndim != 2:
        return None
    with np.errstate(invalid="ignore"):
        far = np.flatnonzero((np.isfinite(array) & (np.abs(array) > COORDINATE_BOUND)).any(axis=1))  # inf: pydantic
    return int(far[0]) if far.size else None


def shown_row(row: list) -> str:
    return "[" + ", ".join(f"{c:.3g}" if isinstance(c, float) else str(c)[:30] for c in row) + "]"


def _row_problems(loc: tuple, rows: Any, n: int, dim: int, thrust: bool) -> list[tuple[tuple, str]]:
    if not isinstance(rows, list):
        return []  # a sampler, or a type error reported elsewhere
    if len(rows) != n:
        return [(loc, f"expected {n} rows (swarm.n = {n}), got {len(rows)}")]
    problems = []
    if not thrust and (far := _far_row(rows)) is not None:
        problems.append((loc + (far,), f"expected coordinates within +-{COORDINATE_BOUND:g}, got "
                         f"{shown_row(rows[far])}"))
    for i, row in enumerate(rows):
        if not isinstance(row, list):
            continue
        if len(row) != dim:
            problems.append((loc + (i,), f"expected {dim} numbers (swarm.dim = {dim}), got {len(row)}"))
        elif thrust and all(isinstance(c, (int, float)) and c == 0 for c in row):
            problems.append((loc + (i,), f"expected a non-zero thrust vector, got {[float(c) for c in row]}"))
        elif thrust and (length := _thrust_length(row)) is not None and not (
                THRUST_RANGE[0] <= length <= THRUST_RANGE[1]):
            problems.append((loc + (i,), f"expected a thrust vector of length in [{THRUST_RANGE[0]:g}, "
                             f"{THRUST_RANGE[1]:g}], got length {length:.3g}"))
    return problems


def _agent_problem(loc: tuple, agent: int, n: int) -> tuple[tuple, str]:
    return loc, f"expected an agent index in [0, {n - 1}] (swarm.n = {n}), got {agent}"


def consistency_problems(n: int, dim: int, swarm: dict, goal: dict, controller: dict | None = None
                         ) -> list[tuple[tuple, str]]:
    """Problems between fields: row counts and lengths against ``swarm.n`` and ``swarm.dim``,
    zero thrust, agent indices, controllers that do not fit the swarm. Works on plain
    data, so the spec loader can also run it on a spec whose other fields are invalid
    and report everything at once."""
    problems = _row_problems(("swarm", "positions"), swarm.get("positions"), n, dim, thrust=False)
    problems += _row_problems(("swarm", "thrust"), swarm.get("thrust"), n, dim, thrust=True)
    # The registered controller's own rules (Controller.problems); an unknown kind (or a list, a mapping)
    # is reported by the discriminated union.
    kind = goal.get("kind") if isinstance(goal, dict) else None
    if isinstance(controller, dict) and isinstance(controller.get("kind"), str):
        entry = registry.kinds().get(controller["kind"])
        if entry is not None:
            problems += entry.controller.problems(n, dim, kind if isinstance(kind, str) else None, controller)
    if not isinstance(goal, dict):
        return problems
    if kind == "points":
        problems += _row_problems(("goal", "targets"), goal.get("targets"), n, dim, thrust=False)
    if kind == "pair" and isinstance(goal.get("agents"), (list, tuple)):
        agents = list(goal["agents"])
        problems += [_agent_problem(("goal", "agents", i), agent, n) for i, agent in enumerate(agents)
                     if isinstance(agent, int) and not 0 <= agent < n]
        if len(agents) == 2 and agents[0] == agents[1]:
            problems.append((("goal", "agents"), f"expected two different agents, got {agents}"))
    agent = goal.get("agent")
    if kind == "agent" and isinstance(agent, int) and agent >= n:
        problems.append(_agent_problem(("goal", "agent"), agent, n))
    if kind == "coordinates" and isinstance(goal.get("targets"), list):
        seen = set()
        for i, target in enumerate(goal["targets"]):
            if not isinstance(target, dict):
                continue
            agent, axis = target.get("agent"), target.get("axis")
            if not (isinstance(agent, int) and isinstance(axis, str)):
                continue  # a list or mapping here is a type error, reported by the model (and unhashable)
            if agent >= n:
                problems.append(_agent_problem(("goal", "targets", i, "agent"), agent, n))
            if axis in AXIS_INDEX and AXIS_INDEX[axis] >= dim:
                problems.append((("goal", "targets", i, "axis"),
                                 f"expected axis x or y for a planar swarm (swarm.dim = 2), got {axis!r}"))
            if (agent, axis) in seen:
                problems.append((("goal", "targets", i),
                                 f"expected each (agent, axis) at most once, got agent {agent} axis {axis} again"))
            seen.add((agent, axis))
    return problems


class SpecConsistencyError(SwarmctlError, ValueError):
    """Cross-field problems, each with the key path it belongs to."""

    def __init__(self, problems: list[tuple[tuple, str]]):
        self.problems = problems
        super().__init__("; ".join(f"{'.'.join(map(str, loc))}: {msg}" for loc, msg in problems))
