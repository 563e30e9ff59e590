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

Nothing here simulates, controls or writes files; cvxpy is loaded with the first LP
or SDP problem, not with these modules.
"""

from swarmctl.theory.meeting import (
    fastest_meeting_time,
    four_agent_integrated_rotation,
    four_agent_meeting_point,
    meeting_matrix,
    pairwise_meeting_points,
    planar_fastest_meeting,
    planar_meeting_point,
    planar_meeting_point_from_thrust,
    two_agent_meeting,
)
from swarmctl.theory.plan import SegmentPlan
from swarmctl.theory.planner import ACCEPT_RTOL, minimum_time, solve, special_svd, tetrahedron_plan
from swarmctl.theory.reachability import controllable_dof, rv_rank
from swarmctl.theory.sdp import TimeSDP, quaternion_map, rotation_from_gram

__all__ = [
    "ACCEPT_RTOL",
    "SegmentPlan",
    "TimeSDP",
    "controllable_dof",
    "fastest_meeting_time",
    "four_agent_integrated_rotation",
    "four_agent_meeting_point",
    "meeting_matrix",
    "minimum_time",
    "pairwise_meeting_points",
    "planar_fastest_meeting",
    "planar_meeting_point",
    "planar_meeting_point_from_thrust",
    "quaternion_map",
    "rotation_from_gram",
    "rv_rank",
    "solve",
    "special_svd",
    "tetrahedron_plan",
    "two_agent_meeting",
]
