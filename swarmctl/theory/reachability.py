"""What one shared rotation can reach: the integrated rotation, ranks and the reachable set.

Whatever the commands, agent i ends at ``x_i + S v_i`` with the integrated rotation
``S = sum_j t_j R_j`` (body thrust ``v_i``, absolute orientations ``R_j``; see
``docs/reachability.md``). In space the cone of such S is every 3x3 matrix (0 is
interior to conv SO(3)); in the plane it is every scaled rotation. So a goal
``C x = d`` is a linear system in the entries of S, ``G vec(S) = d - C x0``
(:func:`goal_map`), and everything here is linear algebra on it:

* ``R_v`` of eq. (14) (:func:`rv_matrix`) and its rank, ``3 rank(V)`` (at most 9) in space;
* :func:`reachability_of`: the rank of G and the least-squares residual of the goal against
  its range, the least ``|C x - d|`` any command sequence reaches (0 when reachable);
* :func:`objective_floor`: the same residual as an objective ``V = 1/2 |C x - d|^2``,
  where greedy feedback without perturbations stalls.

``vec`` of a matrix is row-major (``S.reshape(-1)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmctl.core.goals import Goal
from swarmctl.core.numerics import finite_lstsq, finite_svd
from swarmctl.core.rotations import haar, rot2
from swarmctl.core.swarm import SwarmState, check_agents

from .linalg import SPAN_RTOL, matrix_rank, rank_from_singular_values


def check_rotations(rotations: np.ndarray, dim: int) -> np.ndarray:
    """``rotations`` as a float array ``(N, dim, dim)``, ``N >= 1``; ValueError otherwise."""
    rotations = np.asarray(rotations, dtype=float)
    if rotations.ndim != 3 or rotations.shape[1:] != (dim, dim) or len(rotations) < 1:
        raise ValueError(f"Expected rotations to have shape (N, {dim}, {dim}) with N >= 1, got {rotations.shape}")
    return rotations


def rv_matrix(thrust: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """``R_v`` of eq. (14), ``(n d, N)``: column j stacks ``R_j v_1, ..., R_j v_n`` (agent-major),
    i.e. ``vec(V R_j^T)``; the LP's displacement matrix."""
    thrust = check_agents("thrust", thrust)
    n, dim = thrust.shape
    rotations = check_rotations(rotations, dim)
    return np.einsum("jab,ib->iaj", rotations, thrust).reshape(n * dim, len(rotations))


def rv_rank(thrust: np.ndarray, rotations: np.ndarray | None = None,
            rng: np.random.Generator | None = None) -> int:
    """Numerical rank of ``R_v`` (eq. 14) for ``rotations`` ``(N, d, d)``: the position DOF
    these candidate rotations control.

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
    return matrix_rank(rv_matrix(thrust, rotations))


def controllable_dof(thrust: np.ndarray) -> int:
    """Position DOF a shared rotation controls: ``3 rank(V)`` (<= 9) in space, 2 in the plane.

    The map ``S -> S V^T`` on all 3x3 matrices has rank ``3 rank(V)``; in the plane S is a
    scaled rotation (2 parameters) and ``S v != 0`` for any non-zero v.
    """
    thrust = check_agents("thrust", thrust)
    if thrust.shape[1] == 2:
        return 2
    return 3 * matrix_rank(thrust)


def span_basis(dim: int) -> np.ndarray:
    """A basis ``(k, d, d)`` of the span of the reachable integrated rotations: the nine
    matrices ``E_ab`` in space (``vec`` order), ``I`` and the quarter turn in the plane."""
    if dim == 3:
        return np.eye(9).reshape(9, 3, 3)
    if dim == 2:
        return np.array([np.eye(2), [[0.0, -1.0], [1.0, 0.0]]])
    raise ValueError(f"Expected dim 2 or 3, got {dim}")


def goal_map(goal: Goal, thrust: np.ndarray) -> np.ndarray:
    """``G`` of shape ``(m, k)`` (``k = 9`` in space): ``C x_end = C x0 + G s`` with
    ``x_end,i = x0,i + S v_i`` (``s = vec(S)``, row-major). Realizing the goal is
    ``G s = d - C x0``. Pass body thrust for absolute orientations S, world thrust for
    orientations relative to the current one. O(n): C is applied to each of the k
    displacement fields, never formed."""
    thrust = check_agents("thrust", thrust)
    fields = np.einsum("kab,ib->kia", span_basis(thrust.shape[1]), thrust)  # (k, n, d): B_k v_i
    return np.stack([goal.map.apply(field) for field in fields], axis=1)


@dataclass(frozen=True)
class Reachability:
    """``G s = b`` against the range of G: ``basis`` ``(m, r)`` spans the range (``r`` is its
    rank), ``floor = |b - P b|`` is the least reachable ``|C x - d|`` (P the projection)."""

    rank: int
    basis: np.ndarray
    floor: float

    def reachable(self, b: np.ndarray) -> bool:
        """True when the residual is round-off relative to ``|b|``."""
        return self.floor <= SPAN_RTOL * float(np.linalg.norm(b))


def reachability_of(G: np.ndarray, b: np.ndarray) -> Reachability:
    """The rank of G and the least-squares residual of ``b`` against its range
    (``docs/reachability.md``)."""
    U, s, _ = finite_svd(G, "the goal map G", full_matrices=False)
    r = rank_from_singular_values(s)
    basis = U[:, :r]
    outside = b - basis @ (basis.T @ b)
    return Reachability(r, basis, float(np.linalg.norm(outside)))


def objective_floor(state: SwarmState, goal: Goal) -> tuple[float, np.ndarray]:
    """The least ``V = 1/2 |C x - d|^2`` over every reachable configuration, and an
    integrated rotation S (relative to the current orientation) that attains it.

    Uses the world thrust, so it holds from the current orientation on.
    """
    G = goal_map(goal, state.world_thrust())
    b = goal.error(state.positions)
    floor = reachability_of(G, b).floor
    s = finite_lstsq(G, b, "the goal map G and the goal error")[0]
    return 0.5 * floor * floor, np.tensordot(s, span_basis(state.dim), axes=1)
