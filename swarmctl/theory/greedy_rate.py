"""How fast exact greedy feedback brings three agents to fixed goals (``docs/greedy.md#how-fast``).

A measured law, not a theorem: late in a run the objective falls by the same factor every
step, ``rho = ((kappa - 1) / (kappa + 1))^2``, the factor of steepest descent with exact line
search on a quadratic of condition number ``kappa``, where

    kappa = |V|_F^2 / sigma_min(V)^2

is the condition of the body thrusts ``V`` (3 x 3, rows ``v_i``; ``|V|_F^2 = 3`` for unit thrusts).
Greedy settles into a zig-zag: the held orientation alternates between two a half-turn
apart, each step undoing most of the last. Nearly coplanar thrusts (small ``sigma_min``)
make ``kappa`` large and ``rho`` close to 1: a slow run, not a stall. From the start,
``log(V0 / tol) / -log(rho)`` predicts the number of steps to ``tol``; docs/greedy.md gives
the numbers it was checked on.
"""

from __future__ import annotations

import math

import numpy as np


def thrust_condition(thrust: np.ndarray) -> float:
    """``kappa = |V|_F^2 / sigma_min(V)^2`` of body thrusts ``(n, d)`` with ``n >= d``; inf when
    ``V`` has rank below ``d`` (then some errors cannot be reduced at all)."""
    thrust = np.asarray(thrust, dtype=float)
    smallest = float(np.linalg.svd(thrust, compute_uv=False)[-1])
    total = float(np.sum(thrust**2))
    return math.inf if smallest <= 1e-15 * math.sqrt(total) else total / smallest**2


def zigzag_contraction(kappa: float) -> float:
    """The late per-step factor ``V_{k+1} / V_k = ((kappa - 1) / (kappa + 1))^2``."""
    return 1.0 if math.isinf(kappa) else ((kappa - 1.0) / (kappa + 1.0)) ** 2


def predicted_steps(initial_objective: float, tol: float, thrust: np.ndarray) -> float:
    """Steps from ``initial_objective`` to ``tol`` at the zig-zag factor of ``thrust``; inf if it is 1."""
    if initial_objective <= tol:
        return 0.0
    rho = zigzag_contraction(thrust_condition(thrust))
    return math.inf if rho >= 1.0 else math.log(initial_objective / tol) / -math.log(rho)
