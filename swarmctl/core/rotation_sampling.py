"""Candidate rotation sets for the open-loop LP (paper §III-D, §IV) and LP-based feedback.

Every sampler returns absolute orientations (body -> world) as an array of shape
``(count, 3, 3)``, drawn from an explicit ``numpy.random.Generator``:

* ``euler-xyx`` (paper §IV): ``Rx(a) Ry(b) Rx(c)`` with ``a, b, c`` uniform on
  ``[0, 2 pi)``, drawn as ``rng.uniform(0, 2 pi, size=(count, 3))`` (row = ``(a, b, c)``).
  Uniform Euler angles are *not* uniform rotations.
* ``chain`` (the reference code): ``R_1 = I`` and ``R_{j+1} = R_j Rx(u_j)`` for odd
  ``j``, ``R_j Ry(u_j)`` for even ``j`` (x, y, x, y, ... increments about the current
  body axes), with ``u`` drawn as ``rng.uniform(0, 2 pi, size=count - 1)``.
* ``haar``: uniformly distributed rotations (``scipy Rotation.random(count, rng=rng)``).

All matrices are orthogonal to round-off (each is pulled back onto SO(3)).
"""

from __future__ import annotations

from typing import Literal, get_args

import numpy as np

from . import rotations
from .rotations import rotation_class

#: Names accepted by :func:`sample_rotations` (the spec's ``sampler`` of the LP controllers).
RotationSampler = Literal["euler-xyx", "chain", "haar"]
ROTATION_SAMPLERS: tuple[str, ...] = get_args(RotationSampler)


def check_kind(kind: str) -> str:
    """Return ``kind`` or raise a ValueError listing the accepted sampler names."""
    if kind not in ROTATION_SAMPLERS:
        raise ValueError(f"Expected kind to be one of {', '.join(map(repr, ROTATION_SAMPLERS))}, got {kind!r}")
    return kind


def xyx_matrices(angles: np.ndarray) -> np.ndarray:
    """``Rx(a) Ry(b) Rx(c)`` for each row ``(a, b, c)`` of ``angles`` ``(k, 3)``, as ``(k, 3, 3)``.

    scipy's intrinsic (upper-case) ``"XYX"`` sequence is exactly this product.
    """
    angles = np.asarray(angles, dtype=float)
    if angles.ndim != 2 or angles.shape[1] != 3:
        raise ValueError(f"Expected angles to have shape (k, 3), got {angles.shape}")
    return rotation_class().from_euler("XYX", angles).as_matrix()


def _chain(u: np.ndarray) -> np.ndarray:
    # The running products R_{j+1} = Rx(u_0) Ry(u_1) ... by a prefix scan: log2(count)
    # batched products instead of one small product per link (numpy spends microseconds
    # on each 3x3 product). The LP-selected feedback draws a fresh chain at almost every
    # step, so this runs per step.
    c, s = np.cos(u), np.sin(u)
    one, zero = np.ones_like(u), np.zeros_like(u)
    about_x = np.stack([one, zero, zero, zero, c, -s, zero, s, c], axis=1)
    about_y = np.stack([c, zero, s, zero, one, zero, -s, zero, c], axis=1)
    steps = np.where((np.arange(len(u)) % 2 == 0)[:, None], about_x, about_y).reshape(len(u), 3, 3)
    shift = 1
    while shift < len(steps):  # Hillis-Steele: steps[i] becomes the product of links i - 2 shift + 1 .. i
        steps[shift:] = steps[:-shift] @ steps[shift:]
        shift *= 2
    return np.concatenate([np.eye(3)[None], steps])


def sample_rotations(kind: str, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` candidate orientations of the given ``kind``, shape ``(count, 3, 3)``."""
    check_kind(kind)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ValueError(f"Expected count to be an integer >= 1, got {count!r}")
    count = int(count)
    if kind == "euler-xyx":
        R = xyx_matrices(rng.uniform(0.0, 2.0 * np.pi, size=(count, 3)))
    elif kind == "chain":
        R = _chain(rng.uniform(0.0, 2.0 * np.pi, size=count - 1))
    else:
        R = rotation_class().random(count, rng=rng).as_matrix().reshape(count, 3, 3)
    return rotations.renormalize(R)
