"""The time-optimal open-loop planner (beyond the paper, DESIGN.md section 5).

``OptimalPlan`` solves once at reset with :func:`swarmctl.optimal.solve` (closed form
``T* = s1 + s2 - sign(det S) s3`` where the goal fixes S, the two-agent meeting, the
SDP otherwise), has the simulator execute the plan before accepting it, then plays it
back one segment per step like :class:`swarmctl.controllers.openloop.LPPlan`.
"""

from __future__ import annotations

import numpy as np

from .. import optimal
from ..goals import Goal
from ..model import SwarmState
from .base import Command, Report, plan_report


class OptimalPlan:
    """Least-total-time open-loop plan of at most 4 segments (3 in the closed form).

    ``mode='exact'`` reaches the goal or reports ``infeasible`` with the least-squares
    residual of the reachable set; ``mode='closest'`` goes to the least residual in the
    least time. ``solver`` is the SDP solver (CLARABEL or SCS; the other is the fallback).
    """

    name = "optimal"
    open_loop = True

    def __init__(self, mode: str = "exact", solver: str = "CLARABEL"):
        if mode not in optimal.MODES:
            raise ValueError(f"Expected mode to be one of {', '.join(map(repr, optimal.MODES))}, got {mode!r}")
        self.mode = mode
        self.sdp = optimal.TimeSDP(solver)  # checks the solver; one cvxpy problem per shape, reused

    def reset(self, state: SwarmState, goal: Goal, rng: np.random.Generator) -> None:
        if state.dim != 3:
            raise ValueError(f"Expected a 3D swarm for the optimal planner, got dim {state.dim}")
        self.goal = goal
        self.solution: optimal.OptimalSolution = optimal.solve(state, goal, self.mode, self.sdp)
        self.plan = self.solution.plan if self.solution.ok else optimal.EMPTY_PLAN
        self._next = 0

    def __call__(self, state: SwarmState, goal: Goal) -> list[Command]:
        if self._next >= self.plan.segments:
            return []
        self._next += 1
        return self.plan.commands(state.orientation, self._next - 1)

    def report(self, result) -> Report:
        solution = self.solution
        executed = float(np.linalg.norm(self.goal.error(result.positions[-1])))
        metrics = {
            "solver_status": solution.status,
            "segments": self.plan.segments,
            "optimal_time": solution.optimal_time,
            "plan_time": self.plan.total_time if solution.ok else None,
            # The least reachable |C x - d| when there is no plan (infeasible), else the end state's.
            "residual": executed if solution.ok else solution.floor,
        }
        return plan_report(
            ok=solution.ok, status=solution.status, failure=f"optimal {solution.status}: {solution.message}",
            metrics=metrics, plan_time=self.plan.total_time, optimal_time=solution.optimal_time,
            describe=lambda: (f"{result.message}; optimal plan ({solution.method}, {solution.status}) of "
                              f"{self.plan.segments} segments, T* = {solution.optimal_time:.9g}, plan time "
                              f"{self.plan.total_time:.9g}, residual |C x - d| = {executed:.3g}: "
                              f"{solution.message}"))
