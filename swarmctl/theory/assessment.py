"""What a shared rotation can and cannot do for a given swarm and goal, as one report.

:func:`analyze` collects the rank of R_v (eq. 14), the controllable DOF, the least
reachable objective (:func:`~swarmctl.theory.reachability.objective_floor`: zero exactly
when the goal is reachable; greedy feedback without perturbations stalls there) and the
meeting points of the paper (``swarmctl analyze``; ``docs/reachability.md``).
"""

from __future__ import annotations

import math

from swarmctl.core.goals import Goal
from swarmctl.core.swarm import SwarmState

from . import meeting
from .linalg import matrix_rank
from .reachability import controllable_dof, objective_floor, rv_rank


def analyze(state: SwarmState, goal: Goal) -> dict:
    """A report, as plain data: ranks, controllable DOF, the objective floor and meetings."""
    n, dim = state.n_agents, state.dim
    w = state.world_thrust()
    floor, _ = objective_floor(state, goal)
    objective = goal.objective(state.positions)
    report: dict = {
        "n_agents": n,
        "dim": dim,
        "thrust_rank": matrix_rank(state.thrust),
        "rv_rank": rv_rank(w),
        "controllable_dof": controllable_dof(w) if dim == 3 else rv_rank(w),
        "goal_equations": matrix_rank(goal.C),
        "objective": objective,
        "objective_floor": floor,
        # An infinite objective (or floor) is no evidence of anything: inf <= 1e-12 * inf held.
        "reachable": bool(math.isfinite(objective) and math.isfinite(floor) and floor <= 1e-12 * max(1.0, objective)),
    }
    if dim == 3 and n == 4:
        try:
            report["meeting_point"] = meeting.four_agent_meeting_point(state.positions, w).tolist()
        except meeting.SingularMeetingError as exc:
            report["meeting_point_error"] = str(exc)
    if n == 2:
        try:
            report["fastest_meeting_time"] = meeting.fastest_meeting_time(*state.positions, *w)
        except ValueError as exc:
            report["meeting_error"] = str(exc)
    if dim == 2 and n >= 2:
        report["pairwise_meetings"] = [
            {"i": i, "j": j, "x": float(p[0]), "y": float(p[1]), "time": t}
            for i, j, p, t in meeting.pairwise_meeting_points(state.positions, w)
        ]
    return report
