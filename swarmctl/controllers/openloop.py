"""Open-loop planners: solve once at reset, then play the plan back one segment per step.

``LPPlan`` is the paper's minimum-time LP (eq. 27, §IV) over a random candidate set,
generalised to any goal ``C x = d`` (``swarmctl.lp``). Final positions depend on the
plan only through ``S = sum_j t_j R_j`` (§III-C), so the segment order changes the
path but not where the agents end up.
"""

from __future__ import annotations

import numpy as np

from .. import optimal
from ..goals import Goal
from ..lp import LPSolution, TimeLP, rank_of_rv
from ..model import SwarmState
from ..rotation_sets import check_kind, sample_rotations
from .base import Command, Report, Rotate, Translate, plan_report

ORDERS = ("solved", "sorted")


class LPPlan:
    """Minimum-time open-loop plan over ``rotations`` candidates drawn by ``sampler``.

    ``order="solved"`` plays the selected segments in the candidates' index order,
    ``order="sorted"`` by decreasing duration. A plan that the LP could not produce
    (infeasible, unbounded, solver error) is empty, and :meth:`report` gives the LP's
    status and its reason in words. The report also carries ``optimal_time``, T* of the same
    problem over all rotations (:func:`swarmctl.optimal.optimal_time`; null when the goal is
    unreachable), and ``time_ratio`` = plan time / T* (>= 1: Fig. 7a with its limit).
    """

    name = "lp"
    open_loop = True

    def __init__(self, sampler: str = "euler-xyx", rotations: int = 200, order: str = "solved"):
        check_kind(sampler)
        if isinstance(rotations, bool) or not isinstance(rotations, (int, np.integer)) or rotations < 1:
            raise ValueError(f"Expected rotations to be an integer >= 1, got {rotations!r}")
        if order not in ORDERS:
            raise ValueError(f"Expected order to be one of {', '.join(map(repr, ORDERS))}, got {order!r}")
        self.sampler, self.rotations, self.order = sampler, int(rotations), order
        self._lps: dict[tuple[int, int], TimeLP] = {}  # one cvxpy problem per shape, reused across runs
        self._sdp: optimal.TimeSDP | None = None  # for T*, where the closed form does not apply

    def reset(self, state: SwarmState, goal: Goal, rng: np.random.Generator) -> None:
        if state.dim != 3:
            raise ValueError(f"Expected a 3D swarm for the LP planner, got dim {state.dim}")
        self.goal = goal
        self.candidates = sample_rotations(self.sampler, self.rotations, rng)
        shape = (goal.C.shape[0], self.rotations)
        if shape not in self._lps:
            self._lps[shape] = TimeLP(*shape)
        self.solution: LPSolution = self._lps[shape].solve_goal(goal, state.positions, state.thrust,
                                                                self.candidates)
        self.controllable_dof = rank_of_rv(state.thrust, self.candidates)
        if self._sdp is None:
            self._sdp = optimal.TimeSDP()
        self.optimal_time = optimal.optimal_time(state, goal, self._sdp)
        if self.solution.ok:
            support = self.solution.support  # index order
            if self.order == "sorted":
                support = support[np.argsort(-self.solution.durations[support], kind="stable")]
            self.plan = [(self.candidates[j], float(self.solution.durations[j])) for j in support]
        else:
            self.plan = []
        self._next = 0

    def __call__(self, state: SwarmState, goal: Goal) -> list[Command]:
        if self._next >= len(self.plan):
            return []
        R, duration = self.plan[self._next]
        self._next += 1
        # Body-frame increment that lands on the absolute orientation R: R_now (R_now^T R) = R.
        return [Rotate(state.orientation.T @ R), Translate(duration)]

    def report(self, result) -> Report:
        solution = self.solution
        residual = float(np.linalg.norm(self.goal.error(result.positions[-1])))
        metrics = {
            "solver_status": solution.status,
            "segments": solution.segments,
            "plan_time": solution.total_time if solution.ok else None,
            "residual": residual,
            "lp_solves": 1,
            "controllable_dof": self.controllable_dof,
            "optimal_time": self.optimal_time,
        }
        return plan_report(
            ok=solution.ok, status=solution.status, failure=f"LP {solution.status}: {solution.message}",
            metrics=metrics, plan_time=solution.total_time, optimal_time=self.optimal_time,
            describe=lambda: (f"{result.message}; LP plan ({solution.status}) of N_k = {solution.segments} segments "
                              f"from {self.rotations} {self.sampler} candidates, plan time "
                              f"{solution.total_time:.6g}, residual |C x - d| = {residual:.3g}"))
