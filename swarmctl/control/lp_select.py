"""Feedback over LP-selected rotations: the reference ``ClosedloopLP.m`` (paper §IV, Fig. 7b (ii)).

The controller keeps a current set of rotations: those with non-zero duration in the
minimum-time LP (``swarmctl.theory.lp``) solved from the current state over a fresh set of
``candidates`` random rotations. Each step it holds the rotation of that set with the
largest eq.-(31) step. When the best step falls below ``min_step`` it re-solves the
LP from the current state with a fresh candidate set (at most ``max_resolves`` times
in one step) and picks again. One :class:`~swarmctl.theory.lp.TimeLP` (cvxpy Parameters)
serves every re-solve of a run.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from swarmctl.core.commands import Command, Rotate, Translate
from swarmctl.core.goals import Goal
from swarmctl.core.rotation_sampling import RotationSampler, check_kind, sample_rotations
from swarmctl.core.swarm import SwarmState
from swarmctl.theory.lp import TimeLP

from . import metrics as m
from .base import Controller, ControllerReport
from .registry import ControllerKind, register
from .settings import ControllerSettings


class LPSelectSettings(ControllerSettings):
    """Feedback over LP-selected rotations (reference ClosedloopLP, paper Fig. 7b, method ii)."""

    kind: Literal["lp_select"]
    sampler: RotationSampler = "euler-xyx"
    candidates: int = Field(51, ge=1, description="candidate rotations per LP solve")
    min_step: float = Field(0.02, ge=0, description="re-solve the LP when the best step falls below this")
    max_resolves: int = Field(20, ge=1, description="at most this many LP re-solves per control step")


class LPSelect(Controller):
    """Hold the LP-selected rotation with the largest eq.-(31) step; re-solve when it gets short."""

    name = "lp_select"
    title = "LP-selected rotations"
    dims = (3,)
    dims_reason = "it samples 3D rotations"

    def __init__(self, sampler: str = "euler-xyx", candidates: int = 51, min_step: float = 0.02,
                 max_resolves: int = 20):
        check_kind(sampler)
        if isinstance(candidates, bool) or not isinstance(candidates, (int, np.integer)) or candidates < 1:
            raise ValueError(f"Expected candidates to be an integer >= 1, got {candidates!r}")
        if not min_step >= 0:  # inf re-solves every step (the reference's LP_mode = 1)
            raise ValueError(f"Expected min_step >= 0 (inf: re-solve every step), got {min_step}")
        if isinstance(max_resolves, bool) or not isinstance(max_resolves, (int, np.integer)) or max_resolves < 1:
            raise ValueError(f"Expected max_resolves to be an integer >= 1, got {max_resolves!r}")
        self.sampler, self.candidates = sampler, int(candidates)
        self.min_step, self.max_resolves = float(min_step), int(max_resolves)
        self._lps: dict[tuple[int, int], TimeLP] = {}

    def reset(self, state: SwarmState, goal: Goal, rng: np.random.Generator) -> None:
        self.check(state, goal)
        self.rng = rng
        shape = (goal.rows, self.candidates)
        if shape not in self._lps:
            self._lps[shape] = TimeLP(*shape)
        self.lp = self._lps[shape]
        self.selected = np.zeros((0, 3, 3))  # empty: the first step solves the LP
        self.lp_solves = 0
        self.fallbacks = 0

    def _resolve(self, state: SwarmState, goal: Goal) -> float:
        """Re-solve from ``state`` over fresh candidates; return the LP's total time (inf if none)."""
        candidates = sample_rotations(self.sampler, self.candidates, self.rng)
        solution = self.lp.solve_goal(goal, state.positions, state.thrust, candidates)
        self.lp_solves += 1
        if solution.ok and solution.segments > 0:
            self.selected = candidates[solution.support]
            return solution.total_time
        else:
            # The LP is infeasible (e.g. more than 9 position equations, §III-C), failed, or
            # selects nothing: fall back to the whole candidate set so the controller still
            # moves, like random-rotation feedback with the best of `candidates` rotations.
            self.selected = candidates
            self.fallbacks += 1
            return float("inf")

    def _best(self, state: SwarmState, goal: Goal) -> tuple[np.ndarray | None, float]:
        best, best_tau = None, -1.0
        for R in self.selected:
            tau = goal.optimal_step(state.positions, state.world_thrust(R))
            if tau > best_tau:
                best, best_tau = R, tau
        return best, best_tau

    def __call__(self, state: SwarmState, goal: Goal) -> list[Command]:
        best, tau = self._best(state, goal)
        for _ in range(self.max_resolves):
            if tau >= self.min_step:
                break
            plan_time = self._resolve(state, goal)
            R, step = self._best(state, goal)
            if step > tau:  # keep the best rotation seen this step, old set or new
                best, tau = R, step
            if plan_time < self.min_step:
                # The whole minimum-time plan from here is shorter than min_step, so no hold
                # can be expected to reach it (for goals with |C R V| independent of R, as
                # for fixed points with equal speeds, tau <= |e| / |C w| <= minimum time):
                # stop re-solving in this step. Near the goal this is every step.
                break
        # Body-frame increment that lands on the absolute orientation: R_now (R_now^T R) = R.
        return [Rotate(state.orientation.T @ best), Translate(max(tau, 0.0))]

    def report(self, result) -> ControllerReport:
        return ControllerReport(metrics={"lp_solves": self.lp_solves})


register(ControllerKind(
    "lp_select", LPSelect, LPSelectSettings,
    lambda s: LPSelect(sampler=s.sampler, candidates=s.candidates, min_step=s.min_step, max_resolves=s.max_resolves),
    metrics=(m.LP_SOLVES,)))
