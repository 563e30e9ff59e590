"""The theory of one shared rotation: what it can reach, how fast, and the planners.

Modules, each one concept (``docs/reachability.md``, ``docs/minimum-time.md``):

* ``linalg``: ranks and ranges with the one set of tolerances;
* ``reachability``: the integrated rotation S, ``R_v`` (eq. 14), the goal map and the
  least reachable objective;
* ``meeting``: meeting points and the fastest meeting (eq. 3, 22-26);
* ``plan``: :class:`SegmentPlan`, orientations held for durations;
* ``lp``: the minimum-time LP over candidate rotations (eq. 27);
* ``sdp``: the minimum-time SDP over all rotations;
* ``planner``: T* in closed form and :func:`solve`, the minimum-time planner;
* ``assessment``: :func:`analyze`, all of it as one report.

Nothing here simulates, controls or writes files. ``lp`` and ``sdp`` import cvxpy
(about a second), so the names below are loaded on first use.
"""

from __future__ import annotations

import importlib

_HOMES = {
    "SegmentPlan": "plan", "EMPTY_PLAN": "plan",
    "matrix_rank": "linalg", "RANK_RTOL": "linalg", "SPAN_RTOL": "linalg", "ZERO_FRACTION": "linalg",
    "SOLVER_STATUSES": "linalg",
    "rv_matrix": "reachability", "rv_rank": "reachability", "controllable_dof": "reachability",
    "goal_map": "reachability", "reachability_of": "reachability", "Reachability": "reachability",
    "objective_floor": "reachability",
    "SingularMeetingError": "meeting", "meeting_matrix": "meeting",
    "four_agent_integrated_rotation": "meeting", "four_agent_meeting_point": "meeting",
    "fastest_meeting_time": "meeting", "planar_fastest_meeting": "meeting", "planar_meeting_point": "meeting",
    "planar_meeting_point_from_thrust": "meeting", "pairwise_meeting_points": "meeting",
    "two_agent_meeting": "meeting", "MeetingCircle": "meeting", "least_turn_rotation": "meeting",
    "TimeLP": "lp", "LPSolution": "lp", "polish": "lp",
    "TimeSDP": "sdp", "SDPSolution": "sdp", "quaternion_map": "sdp", "rotation_from_gram": "sdp",
    "gram_plan": "sdp", "refine": "sdp", "SOLVERS": "sdp",
    "special_svd": "planner", "minimum_time": "planner", "tetrahedron_plan": "planner", "solve": "planner",
    "optimal_time": "planner", "OptimalSolution": "planner", "single_vector": "planner", "MODES": "planner",
    "METHODS": "planner", "ACCEPT_RTOL": "planner",
    "analyze": "assessment",
}

__all__ = sorted(_HOMES)


def __getattr__(name: str):
    if name not in _HOMES:
        raise AttributeError(f"module 'swarmctl.theory' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
    globals()[name] = value
    return value
