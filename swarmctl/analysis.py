"""Analytic results of the paper: controllable DOF, meeting points (§II, §III-C).

Pure functions on arrays; one row per agent: positions and thrust are ``(n, 3)`` in
space and ``(n, 2)`` in the plane.

Why these formulas hold. Whatever the command sequence, agent i ends at
``x_i + S v_i`` with the *integrated rotation* ``S = sum_j t_j R_j`` (body thrust
``v_i``). The cone ``{sum_j t_j R_j : t_j >= 0}`` is every 3x3 matrix in space (0 is
interior to conv SO(3)) and every scaled rotation ``rho R_theta`` in the plane.

* ``R_v`` of eq. (14) is the linear map ``S -> (S v_1, ..., S v_n)`` sampled at the
  rotations; its rank is ``3 rank(V)`` (at most 9) in space, 2 in the plane.
* Four agents in space meet where ``x_i + S v_i`` agree (eq. 22-26): nine equations
  for the nine entries of S. Any solution S is reachable (it is in the cone).
* Two agents in the plane: ``S (v2 - v1) = x1 - x2`` has exactly one scaled-rotation
  solution when ``v1 != v2``, so the meeting point is unique; the least time to
  reach it is ``|S| = |x1 - x2| / |v1 - v2|`` with one rotation and one translation.
  The same least time holds in space (DESIGN.md §5).

Because S ranges over the whole cone, the meeting points do not depend on the
current orientation: pass body or world thrust, the answer is the same (for 4 agents
in space, and for 2 in the plane, where the point is ``x2 + (x1 - x2) v2 / (v2 - v1)``
in complex numbers, invariant under rotating both v).
"""

from __future__ import annotations

import itertools

import numpy as np

from .model import check_agents
from .rotations import haar, rot2


class SingularMeetingError(ValueError):
    """The 9x9 matrix of eq. (24) is singular: no unique four-agent meeting point."""


# --- rank of R_v (eq. 14) --------------------------------------------------------


def rv_matrix(thrust: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """``R_v`` of eq. (14): column j stacks ``R_j v_1, ..., R_j v_n``; shape ``(d n, N)``."""
    thrust = check_agents("thrust", thrust)
    d = thrust.shape[1]
    rotations = np.asarray(rotations, dtype=float)
    if rotations.ndim != 3 or rotations.shape[1:] != (d, d):
        raise ValueError(f"Expected rotations to have shape (N, {d}, {d}) for {d}D thrust, got {rotations.shape}")
    # (N, n, d): R_j v_i, then rows agent-major like the paper's stacked Delta x.
    columns = np.einsum("jab,ib->jia", rotations, thrust)
    return columns.reshape(len(rotations), -1).T


def rv_rank(thrust: np.ndarray, rotations: np.ndarray | None = None,
            rng: np.random.Generator | None = None) -> int:
    """Numerical rank of ``R_v`` (eq. 14) for ``rotations`` ``(N, d, d)``.

    Default rotations: 64 Haar-random ones (3D) or 64 uniform angles (2D) from ``rng``
    (``np.random.default_rng(0)`` when None, so the answer is reproducible).
    """
    thrust = check_agents("thrust", thrust)
    if rotations is None:
        rng = np.random.default_rng(0) if rng is None else rng
        if thrust.shape[1] == 3:
            rotations = haar(rng, 64)
        else:
            rotations = np.stack([rot2(a) for a in rng.uniform(0.0, 2.0 * np.pi, 64)])
    return int(np.linalg.matrix_rank(rv_matrix(thrust, rotations)))


def controllable_dof(thrust: np.ndarray) -> int:
    """Position DOF a shared rotation controls: ``3 rank(V)`` (<= 9) in space, 2 in the plane.

    The map ``S -> S V^T`` on all 3x3 matrices has rank ``3 rank(V)``; in the plane S is a
    scaled rotation (2 parameters) and ``S v != 0`` for any non-zero v.
    """
    thrust = check_agents("thrust", thrust)
    if thrust.shape[1] == 2:
        return 2
    return 3 * int(np.linalg.matrix_rank(thrust))


# --- four agents in space (eq. 22-26) --------------------------------------------


def meeting_matrix(thrust: np.ndarray) -> np.ndarray:
    """``R_{Lambda v}`` of eq. (24)-(25), 9x9, acting on R_t flattened row-major.

    Block k is ``R_Lambda(v_{k+1}, v_k) = I_3 kron (v_{k+1} - v_k)^T`` (eq. 25), since
    the row-major flattening gives ``R_t d = (I_3 kron d^T) vec(R_t)``.
    """
    thrust = check_agents("thrust", thrust, dim=3)
    if thrust.shape[0] != 4:
        raise ValueError(f"Expected thrust of 4 agents, shape (4, 3), got {thrust.shape}")
    return np.vstack([np.kron(np.eye(3), (thrust[k + 1] - thrust[k])[None, :]) for k in range(3)])


def four_agent_integrated_rotation(positions: np.ndarray, thrust: np.ndarray, rcond: float = 1e-10) -> np.ndarray:
    """The integrated rotation ``R_t`` (3x3) that solves eq. (23)-(24).

    Raises :class:`SingularMeetingError` when the 9x9 matrix has numerical rank < 9
    (singular values below ``rcond`` times the largest), e.g. two identical thrusts
    or coplanar thrust differences.
    """
    positions = check_agents("positions", positions, dim=3)
    if positions.shape != (4, 3):
        raise ValueError(f"Expected positions of 4 agents, shape (4, 3), got {positions.shape}")
    A = meeting_matrix(thrust)
    s = np.linalg.svd(A, compute_uv=False)
    rank = int(np.sum(s > rcond * s[0])) if s[0] > 0 else 0
    if rank < 9:
        raise SingularMeetingError(
            f"the 9x9 matrix of eq. (24) is singular (rank {rank}): these thrust vectors have no unique "
            f"meeting point (the thrust differences v2-v1, v3-v2, v4-v3 must be linearly independent)"
        )
    b = (positions[:-1] - positions[1:]).reshape(-1)  # x1 - x2, x2 - x3, x3 - x4
    return np.linalg.solve(A, b).reshape(3, 3)


def four_agent_meeting_point(positions: np.ndarray, thrust: np.ndarray) -> np.ndarray:
    """The unique point where four agents can meet, eq. (26): ``x1 + R_t v1``, shape (3,)."""
    thrust = check_agents("thrust", thrust, dim=3)
    R_t = four_agent_integrated_rotation(positions, thrust)
    return np.asarray(positions, dtype=float)[0] + R_t @ thrust[0]


# --- two agents (§II, and the least time in space) --------------------------------


def _vector(name: str, value, dims=(2, 3)) -> np.ndarray:
    value = np.asarray(value, dtype=float)
    if value.ndim != 1 or value.shape[0] not in dims:
        raise ValueError(f"Expected {name} to have shape {' or '.join(f'({d},)' for d in dims)}, got {value.shape}")
    if not np.all(np.isfinite(value)):
        raise ValueError(f"Expected {name} to be finite, got {value.tolist()}")
    return value


def _pair(x1, x2, v1, v2, dims=(2, 3)):
    x1, x2, v1, v2 = (_vector(n, a, dims) for n, a in (("x1", x1), ("x2", x2), ("v1", v1), ("v2", v2)))
    if not x1.shape == x2.shape == v1.shape == v2.shape:
        raise ValueError(f"Expected x1, x2, v1, v2 of one shape, got {x1.shape}, {x2.shape}, {v1.shape}, {v2.shape}")
    return x1, x2, v1, v2


def _identical(v1: np.ndarray, v2: np.ndarray) -> bool:
    return bool(np.linalg.norm(v1 - v2) <= 1e-12 * max(np.linalg.norm(v1), np.linalg.norm(v2)))


def fastest_meeting_time(x1, x2, v1, v2) -> float:
    """Least actuation time for two agents to meet: ``|x1 - x2| / |v1 - v2|`` (2D and 3D).

    The reachable ``S (v1 - v2)`` for total time T is the disc (ball) of radius
    ``T |v1 - v2|``, and one rotation with one translation reaches its boundary.
    Identical thrusts never meet unless they already coincide (time 0).
    """
    x1, x2, v1, v2 = _pair(x1, x2, v1, v2)
    gap = float(np.linalg.norm(x1 - x2))
    if gap == 0.0:
        return 0.0
    if _identical(v1, v2):
        raise ValueError(f"Expected different thrust vectors, got v1 = v2 = {v1.tolist()}: "
                         f"the agents keep their separation and never meet")
    return gap / float(np.linalg.norm(v1 - v2))


def planar_fastest_meeting(x1, x2, v1, v2) -> tuple[np.ndarray, float, float]:
    """Direct solve in the plane: ``(point, theta, time)`` with ``x1 + t R_theta v1 = x2 + t R_theta v2``.

    The rotation must turn ``v1 - v2`` onto ``x2 - x1``:
    ``theta = atan2(x2 - x1) - atan2(v1 - v2)``, ``t = |x2 - x1| / |v1 - v2|``. ``v`` are the
    current world thrusts; ``R_theta`` is applied on top of the current orientation.
    Since the meeting point is unique in the plane, ``point`` is *the* meeting point,
    for any speeds.
    """
    x1, x2, v1, v2 = _pair(x1, x2, v1, v2, dims=(2,))
    t = fastest_meeting_time(x1, x2, v1, v2)
    gap, dv = x2 - x1, v1 - v2
    theta = float(np.arctan2(gap[1], gap[0]) - np.arctan2(dv[1], dv[0])) if t > 0 else 0.0
    return x1 + t * rot2(theta) @ v1, theta, t


def planar_meeting_point(x1, x2, phi1: float, phi2: float) -> np.ndarray:
    """Eq. (3), corrected (DESIGN.md §6): the unique meeting point of two planar agents
    with **equal speeds** and headings ``phi_i`` (the angles of v_i, atan2):

        xhat = x2 + 1/2 [[1, c], [-c, 1]] (x1 - x2),   c = cot((phi2 - phi1) / 2).

    Derivation and check: in complex numbers ``xhat = x2 + (x1 - x2) v2 / (v2 - v1)``
    (from ``S (v2 - v1) = x1 - x2``); with ``|v1| = |v2|`` and ``d = phi2 - phi1``,
    ``v2 / (v2 - v1) = 1 / (1 - e^{-i d}) = (1 - i cot(d/2)) / 2``, which is the matrix
    above. It does not depend on the common speed, but it is wrong for unequal speeds
    (use :func:`planar_meeting_point_from_thrust`). Verified in tests/test_analysis.py
    against :func:`planar_fastest_meeting` (``x1 + t R_theta v1 = x2 + t R_theta v2``)
    on random cases, and by simulating the single rotation and translation.
    Antiparallel headings (c = 0) meet at the midpoint; equal headings never meet
    (ValueError).
    """
    x1, x2 = _vector("x1", x1, (2,)), _vector("x2", x2, (2,))
    half = 0.5 * (float(phi2) - float(phi1))
    sine = np.sin(half)
    if abs(sine) <= 1e-12:
        raise ValueError(f"Expected different headings, got phi1 = {phi1}, phi2 = {phi2} (parallel): "
                         f"agents with equal speed and heading have no meeting point")
    c = np.cos(half) / sine
    return x2 + 0.5 * np.array([[1.0, c], [-c, 1.0]]) @ (x1 - x2)


def planar_meeting_point_from_thrust(x1, x2, v1, v2) -> np.ndarray:
    """The unique meeting point of two planar agents with world thrusts ``v1, v2``.

    Equal speeds (to 1e-12 relative): eq. (3) with the headings ``atan2(v_i)``.
    Unequal speeds: eq. (3) does not apply; the direct solve ``x2 + (x1 - x2) v2 / (v2 - v1)``
    (complex numbers) is used, which exists even for parallel headings of different
    speed. ValueError when ``v1 = v2`` (parallel with equal speed).
    """
    x1, x2, v1, v2 = _pair(x1, x2, v1, v2, dims=(2,))
    if _identical(v1, v2):
        raise ValueError(f"Expected different thrust vectors, got v1 = v2 = {v1.tolist()} "
                         f"(parallel headings, equal speeds): no unique meeting point")
    s1, s2 = np.linalg.norm(v1), np.linalg.norm(v2)
    if abs(s1 - s2) <= 1e-12 * max(s1, s2):
        return planar_meeting_point(x1, x2, np.arctan2(v1[1], v1[0]), np.arctan2(v2[1], v2[0]))
    z = complex(*(x1 - x2)) * complex(*v2) / complex(*(v2 - v1))
    return x2 + np.array([z.real, z.imag])


def pairwise_meeting_points(positions: np.ndarray, thrust: np.ndarray) -> list[tuple[int, int, np.ndarray, float]]:
    """All pairwise meeting points of a planar swarm (Fig. 2): ``(i, j, point, time)`` for
    ``i < j``, where ``time`` is :func:`fastest_meeting_time`. Pairs with identical thrust
    (parallel headings, equal speeds) have no meeting point and are left out, so a
    generic swarm gives ``n (n - 1) / 2`` entries. ``thrust`` is the world thrust."""
    positions = check_agents("positions", positions, dim=2)
    thrust = check_agents("thrust", thrust, dim=2)
    if thrust.shape != positions.shape:
        raise ValueError(f"Expected thrust of shape {positions.shape}, got {thrust.shape}")
    pairs = []
    for i, j in itertools.combinations(range(len(positions)), 2):
        if _identical(thrust[i], thrust[j]):
            continue
        point = planar_meeting_point_from_thrust(positions[i], positions[j], thrust[i], thrust[j])
        pairs.append((i, j, point, fastest_meeting_time(positions[i], positions[j], thrust[i], thrust[j])))
    return pairs
