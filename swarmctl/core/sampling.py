"""Random initial conditions, always from an explicit ``numpy.random.Generator``.

Every sampler returns an ``(n_agents, d)`` array. The reference code's choices are
``normal`` (positions ``randn * 5``, goals ``randn * 2``) and ``positive-octant``
(thrust ``rand(3, n)`` normalized: all in the positive octant, hence nearly parallel
and ill-conditioned); ``sphere`` gives directions uniform on the sphere (or points on
a sphere of radius r, like the ten-agent runs of Fig. 7d).
"""

from __future__ import annotations

import numpy as np


def normal(rng: np.random.Generator, n: int, dim: int, scale: float = 1.0, mean: float = 0.0) -> np.ndarray:
    """Independent normal coordinates."""
    return mean + scale * rng.standard_normal((n, dim))


def uniform(rng: np.random.Generator, n: int, dim: int, low: float = -1.0, high: float = 1.0) -> np.ndarray:
    """Independent uniform coordinates on ``[low, high)``."""
    return rng.uniform(low, high, size=(n, dim))


def positive_octant(rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
    """Unit vectors ``u / |u|`` with ``u`` uniform on ``[0, 1)^d``, as the reference code draws thrust."""
    u = rng.random((n, dim))
    norms = np.linalg.norm(u, axis=1, keepdims=True)
    while np.any(norms == 0.0):  # probability zero, but never divide by it
        redraw = norms[:, 0] == 0.0
        u[redraw] = rng.random((int(redraw.sum()), dim))
        norms = np.linalg.norm(u, axis=1, keepdims=True)
    return u / norms


def sphere(rng: np.random.Generator, n: int, dim: int, radius: float = 1.0) -> np.ndarray:
    """Points uniform on the sphere (circle when ``dim = 2``) of radius ``radius``."""
    u = rng.standard_normal((n, dim))
    norms = np.linalg.norm(u, axis=1, keepdims=True)
    while np.any(norms == 0.0):
        redraw = norms[:, 0] == 0.0
        u[redraw] = rng.standard_normal((int(redraw.sum()), dim))
        norms = np.linalg.norm(u, axis=1, keepdims=True)
    return radius * u / norms


#: The vector samplers of the spec (``{sample: NAME, ...}``), by name.
VECTOR_SAMPLERS = {
    "normal": normal,
    "uniform": uniform,
    "positive-octant": positive_octant,
    "sphere": sphere,
}
