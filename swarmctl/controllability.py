"""What a shared rotation can and cannot do for a given swarm and goal.

Whatever the commands, agent i ends at ``x_i + S v_i`` with the integrated rotation
``S = sum_j t_j R_j`` (DESIGN.md §3). In space the cone of such S is every 3x3
matrix, in the plane every scaled rotation, so the least objective any command
sequence can reach is a linear least-squares problem in S: the *floor*. A goal is
reachable exactly when its floor is zero; greedy feedback without perturbations
stalls at it. :func:`analyze` collects this with the paper's rank and meeting-point
results (``swarmctl analyze``).
"""

from __future__ import annotations

import numpy as np

from . import analysis
from .goals import Goal
from .model import SwarmState


def _basis(dim: int) -> np.ndarray:
    """A basis of the cone's span: all 3x3 matrices, or the scaled planar rotations."""
    if dim == 3:
        return np.eye(9).reshape(9, 3, 3)
    return np.array([np.eye(2), [[0.0, -1.0], [1.0, 0.0]]])


def objective_floor(state: SwarmState, goal: Goal) -> tuple[float, np.ndarray]:
    """The least ``V`` over every reachable configuration, and an integrated rotation S that attains it.

    ``x + vec(V_world S^T)`` is linear in S; the floor is ``1/2 min_S |C (x + B s) - d|^2``.
    Uses the world thrust, so it holds from the current orientation on.
    """
    basis = _basis(state.dim)
    w = state.world_thrust()
    # Column k: the stacked displacements x_i -> basis_k v_i for all agents.
    B = np.stack([(w @ E.T).reshape(-1) for E in basis], axis=1)
    A = goal.C @ B
    b = goal.error(state.positions)
    s, *_ = np.linalg.lstsq(A, b, rcond=None)
    r = b - A @ s
    S = np.tensordot(s, basis, axes=1)
    return 0.5 * float(r @ r), S


def analyze(state: SwarmState, goal: Goal) -> dict:
    """A report, as plain data: ranks, controllable DOF, the objective floor and meetings."""
    n, dim = state.n_agents, state.dim
    w = state.world_thrust()
    floor, _ = objective_floor(state, goal)
    report: dict = {
        "n_agents": n,
        "dim": dim,
        "thrust_rank": int(np.linalg.matrix_rank(state.thrust)),
        "rv_rank": analysis.rv_rank(w),
        "controllable_dof": analysis.controllable_dof(w) if dim == 3 else analysis.rv_rank(w),
        "goal_equations": int(np.linalg.matrix_rank(goal.C)),
        "objective": goal.objective(state.positions),
        "objective_floor": floor,
        "reachable": bool(floor <= 1e-12 * max(1.0, goal.objective(state.positions))),
    }
    if dim == 3 and n == 4:
        try:
            report["meeting_point"] = analysis.four_agent_meeting_point(state.positions, w).tolist()
        except analysis.SingularMeetingError as exc:
            report["meeting_point_error"] = str(exc)
    if n == 2:
        try:
            report["fastest_meeting_time"] = analysis.fastest_meeting_time(*state.positions, *w)
        except ValueError as exc:
            report["meeting_error"] = str(exc)
    if dim == 2 and n >= 2:
        report["pairwise_meetings"] = [
            {"i": i, "j": j, "x": float(p[0]), "y": float(p[1]), "time": t}
            for i, j, p, t in analysis.pairwise_meeting_points(state.positions, w)
        ]
    return report
