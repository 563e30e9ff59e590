"""Feedback controllers: pick a rotation from the current state, hold it for eq. (31)'s step.

All of them choose a rotation R and hold it for the step that minimizes V along
``R V`` (eq. 31 generalised, ``Goal.optimal_step``); they differ in how R is chosen
(the paper's Fig. 7b compares them):

* ``RandomRotation``: a random increment (Haar, or XYX angles uniform on [0, 2 pi]);
* ``Greedy(solver="exact")``: eq. (33) solved globally. Maximizing the rate of
  decrease ``sum_i r_i . R v_i`` over R in SO(d) is Wahba's problem: with
  ``M = sum_i r_i v_i^T = U S W^T`` the optimum is ``U diag(1, .., det(U W^T)) W^T``
  (DESIGN.md §5), one 3x3 SVD per step. Every rotation is reachable through XYX
  angles, so this is the exact minimizer that the paper's search approximates. For
  goals where ``|C R V|`` depends on R (coordinate masks) it is the steepest rate,
  and eq. (31) then gives the exact step along it;
* ``Greedy(solver="nelder-mead", mode=1|2|3)``: the faithful reproduction of the
  reference code: ``fminsearch`` (scipy's Nelder–Mead, same default tolerances) over
  the angles of ``Rx`` or ``Ry`` alternating (mode 1), ``Rx Ry`` (2) or
  ``Rx Ry Rx`` (3), from a random start in [-pi, pi]^k. The step follows the
  paper's eq. (31), not the reference code's slips (DESIGN.md §6).

``LPSelect`` (the LP-selected rotations) lives in ``lp_select.py``.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from ..goals import Goal
from ..model import SwarmState
from ..rotations import project_to_rotation, rx, ry
from ..rotation_sets import sample_rotations
from .base import Command, Rotate, Translate


def best_rotation(residual: np.ndarray, thrust: np.ndarray) -> np.ndarray:
    """``argmax_R sum_i r_i . R v_i`` over SO(d) for residuals and body thrusts ``(n, d)``."""
    return project_to_rotation(residual.T @ thrust)


def _hold(state: SwarmState, goal: Goal, target: np.ndarray) -> list[Command]:
    """Turn to the absolute orientation ``target`` and hold it for eq. (31)'s step."""
    tau = goal.optimal_step(state.positions, state.world_thrust(target))
    return [Rotate(state.orientation.T @ target), Translate(tau)]


def _increment(mode: int, step: int, angles: np.ndarray) -> np.ndarray:
    """The Nelder–Mead mode's increment; mode k has k angles."""
    if mode == 1:  # one angle, about x on even steps and y on odd ones
        return rx(angles[0]) if step % 2 == 0 else ry(angles[0])
    if mode == 2:
        return rx(angles[0]) @ ry(angles[1])
    return rx(angles[0]) @ ry(angles[1]) @ rx(angles[2])


class Greedy:
    """Closed-loop greedy control (paper §III-F)."""

    name = "greedy"

    def __init__(self, solver: str = "exact", mode: int = 3):
        if solver not in ("exact", "nelder-mead"):
            raise ValueError(f"Expected solver 'exact' or 'nelder-mead', got {solver!r}")
        if mode not in (1, 2, 3):
            raise ValueError(f"Expected mode 1, 2 or 3, got {mode!r}")
        self.solver, self.mode = solver, mode

    def reset(self, state: SwarmState, goal: Goal, rng: np.random.Generator) -> None:
        if self.solver == "nelder-mead" and state.dim != 3:
            raise ValueError("Expected a 3D swarm for the Nelder-Mead solver (XYX angles), got a planar one")
        self.rng = rng
        self.step = 0

    def __call__(self, state: SwarmState, goal: Goal) -> list[Command]:
        residual = goal.residual(state.positions)
        if self.solver == "exact":
            target = best_rotation(residual, state.thrust)
        else:
            target = state.orientation @ self._search(residual, state)
        self.step += 1
        return _hold(state, goal, target)

    def _search(self, residual: np.ndarray, state: SwarmState) -> np.ndarray:
        """Nelder–Mead on the angles of this step's increment (minimizes V-dot, eq. 33)."""
        # sum_i r_i . R0 dR v_i = tr(dR^T (R0^T M)) with M = sum_i r_i v_i^T
        P = state.orientation.T @ (residual.T @ state.thrust)
        step = self.step

        def vdot(angles: np.ndarray) -> float:
            return -float(np.sum(_increment(self.mode, step, angles) * P))

        start = self.rng.uniform(-np.pi, np.pi, size=self.mode)
        best = minimize(vdot, start, method="Nelder-Mead")
        return _increment(self.mode, step, best.x)


class RandomRotation:
    """Feedback with random rotations (paper §IV, method (i)): each step turns by a random
    increment and holds it for eq. (31)'s step (zero when the new heading does not help)."""

    name = "random"

    def __init__(self, sampler: str = "haar"):
        if sampler not in ("haar", "euler-xyx"):
            raise ValueError(f"Expected sampler 'haar' or 'euler-xyx', got {sampler!r}")
        self.sampler = sampler

    def reset(self, state: SwarmState, goal: Goal, rng: np.random.Generator) -> None:
        if state.dim != 3:
            raise ValueError("Expected a 3D swarm for random rotations, got a planar one")
        self.rng = rng

    def __call__(self, state: SwarmState, goal: Goal) -> list[Command]:
        increment = sample_rotations(self.sampler, 1, self.rng)[0]
        return _hold(state, goal, state.orientation @ increment)
