"""Feedback controllers: pick a rotation from the current state, hold it for eq. (31)'s step.

``Greedy`` with ``solver="exact"`` solves eq. (33) globally. Maximizing the rate of
decrease ``sum_i r_i . R v_i`` over R in SO(d) is Wahba's problem: with
``M = sum_i r_i v_i^T = U S W^T`` the optimum is ``U diag(1, .., det(U W^T)) W^T``
(DESIGN.md §5), one 3x3 SVD per step. Because every rotation is reachable through
XYX angles, this is the exact minimizer that the paper's Nelder–Mead search
approximates. For goals where ``|C R V|`` depends on R (coordinate masks) it is the
steepest rate, and eq. (31) then gives the exact step along it.
"""

from __future__ import annotations

import numpy as np

from ..goals import Goal
from ..model import SwarmState
from ..rotations import project_to_rotation
from .base import Command, Rotate, Translate


def best_rotation(residual: np.ndarray, thrust: np.ndarray) -> np.ndarray:
    """``argmax_R sum_i r_i . R v_i`` over SO(d) for residuals and body thrusts ``(n, d)``."""
    return project_to_rotation(residual.T @ thrust)


class Greedy:
    """Closed-loop greedy control (paper §III-F) with the exact rotation."""

    name = "greedy"

    def __init__(self, solver: str = "exact"):
        if solver != "exact":
            raise ValueError(f"Expected solver 'exact', got {solver!r}")
        self.solver = solver

    def reset(self, state: SwarmState, goal: Goal, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, state: SwarmState, goal: Goal) -> list[Command]:
        target = best_rotation(goal.residual(state.positions), state.thrust)
        tau = goal.optimal_step(state.positions, state.world_thrust(target))
        # Command the increment in body axes: R <- R (R^T R*) = R*.
        return [Rotate(state.orientation.T @ target), Translate(tau)]
