"""How much of a thrust direction survives one step of eq. (36)'s perturbation.

Eq. (36) replaces ``v`` by ``(v + delta) / |v + delta| |v|`` with ``delta ~ N(0, sigma^2 I)``
(``|v| = 1`` here; the direction is all that moves). The mean cosine between the direction
before and after, in three dimensions, has a closed form (docs/validation.md, "the
convergence law"): with ``u = 1 / (sigma sqrt 2)``,

    E[cos] = (1 - sigma^2) erf(u) + sigma sqrt(2 / pi) exp(-u^2),

about ``1 - sigma^2`` for small sigma and ``(2/3) sqrt(2 / pi) / sigma`` for large: at sigma = 1
half the direction survives a step, at sigma = 3 a sixth, and from there on the thrusts are
effectively drawn afresh every step.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special


def direction_memory(sigma: float | np.ndarray) -> float | np.ndarray:
    """The mean cosine between a unit thrust and its eq. (36) perturbation with ``sigma >= 0``, in 3D;
    1 at sigma = 0."""
    s = np.asarray(sigma, dtype=float)
    if np.any(~np.isfinite(s)) or np.any(s < 0):
        raise ValueError(f"expected sigma >= 0 and finite, got {sigma}")
    with np.errstate(divide="ignore"):
        u = np.where(s > 0, 1.0 / (np.where(s > 0, s, 1.0) * math.sqrt(2.0)), np.inf)
    out = (1.0 - s * s) * special.erf(u) + s * math.sqrt(2.0 / math.pi) * np.exp(-u * u)
    return float(out) if np.ndim(out) == 0 else out
