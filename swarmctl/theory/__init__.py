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

from swarmctl.theory.assessment import analyze
from swarmctl.theory.linalg import RANK_RTOL, SOLVER_STATUSES, SPAN_RTOL, ZERO_FRACTION, matrix_rank
from swarmctl.theory.lp import LPSolution, TimeLP, polish
from swarmctl.theory.meeting import (
    MeetingCircle,
    SingularMeetingError,
    fastest_meeting_time,
    four_agent_integrated_rotation,
    four_agent_meeting_point,
    least_turn_rotation,
    meeting_matrix,
    pairwise_meeting_points,
    planar_fastest_meeting,
    planar_meeting_point,
    planar_meeting_point_from_thrust,
    two_agent_meeting,
)
from swarmctl.theory.plan import EMPTY_PLAN, SegmentPlan
from swarmctl.theory.planner import (
    ACCEPT_RTOL,
    METHODS,
    MODES,
    OptimalSolution,
    minimum_time,
    optimal_time,
    single_vector,
    solve,
    special_svd,
    tetrahedron_plan,
)
from swarmctl.theory.reachability import (
    Reachability,
    controllable_dof,
    goal_map,
    objective_floor,
    reachability_of,
    rv_matrix,
    rv_rank,
)
from swarmctl.theory.sdp import SOLVERS, SDPSolution, TimeSDP, gram_plan, quaternion_map, refine, rotation_from_gram

__all__ = [
    "ACCEPT_RTOL",
    "EMPTY_PLAN",
    "METHODS",
    "MODES",
    "RANK_RTOL",
    "SOLVERS",
    "SOLVER_STATUSES",
    "SPAN_RTOL",
    "ZERO_FRACTION",
    "LPSolution",
    "MeetingCircle",
    "OptimalSolution",
    "Reachability",
    "SDPSolution",
    "SegmentPlan",
    "SingularMeetingError",
    "TimeLP",
    "TimeSDP",
    "analyze",
    "controllable_dof",
    "fastest_meeting_time",
    "four_agent_integrated_rotation",
    "four_agent_meeting_point",
    "goal_map",
    "gram_plan",
    "least_turn_rotation",
    "matrix_rank",
    "meeting_matrix",
    "minimum_time",
    "objective_floor",
    "optimal_time",
    "pairwise_meeting_points",
    "planar_fastest_meeting",
    "planar_meeting_point",
    "planar_meeting_point_from_thrust",
    "polish",
    "quaternion_map",
    "reachability_of",
    "refine",
    "rotation_from_gram",
    "rv_matrix",
    "rv_rank",
    "single_vector",
    "solve",
    "special_svd",
    "tetrahedron_plan",
    "two_agent_meeting",
]
