"""Minimum-time open loop, beyond the paper (DESIGN.md section 5).

Whatever the commands, agent i ends at ``x_i + S v_i`` with the integrated rotation
``S = sum_j t_j R_j`` (body thrust ``v_i``, absolute orientations ``R_j``). The
integrated rotations of total time T are ``T conv SO(3)``, and ``conv SO(3)`` is the set
of matrices whose singular values satisfy ``s1 + s2 - sign(det) s3 <= 1``. So the least
total time that realizes S is

    T*(S) = s1 + s2 - sign(det S) s3        (s1 >= s2 >= s3 >= 0)

and no plan of any number of segments, the paper's LP over any candidate set included,
takes less. What is here:

* :func:`minimum_time` and :func:`tetrahedron_plan`, the closed form: special SVD
  ``S = U diag(s~) W^T`` (U, W in SO(3), ``s~3 = sign(det S) s3``); ``s~ / T*`` lies on the
  face of the tetrahedron with vertices (1,1,1), (1,-1,-1), (-1,1,-1) (the fourth,
  (-1,-1,1), has weight 0), so ``S = sum_k t_k U diag(d_k) W^T`` with
  ``t = ((s1 + s2) / 2, (s1 - s~3) / 2, (s2 - s~3) / 2)``: at most three rotations.
  It applies whenever the goal fixes S (:func:`goal_map` of rank 9): three agents with
  independent thrusts (``S = (Xhat - X) V^{-1}`` in the column convention), four agents
  meeting (eq. 26), nine independent coordinate targets.
* :class:`TimeSDP`: any other linear goal on S. With ``R(q) = A(q q^T)`` (:func:`quaternion_map`)
  ``conv SO(3) = {A(Y) : Y PSD 4x4, tr Y = 1}``, so the least time is
  ``minimize tr Y  s.t.  Y PSD, C (x0 + vec(V A(Y)^T)) = d``; ``Y* = sum_k l_k q_k q_k^T`` gives at
  most four rotations ``R(q_k)`` with durations ``l_k``.
* :func:`two_agent_meeting`: two agents meet fastest in ``T* = |x1 - x2| / |v1 - v2|``
  with one segment; the single-segment meeting points form a circle (:class:`MeetingCircle`).
* :func:`solve`: all of it for a state and a goal, with the ``exact`` and ``closest``
  modes, solver statuses as data, and every plan executed by the simulator before it is
  accepted.

Quaternions are scalar-last ``(x, y, z, w)`` as in ``scipy.spatial.transform`` and
:mod:`swarmctl.rotations`. ``vec`` of a 3x3 matrix is row-major (``S.reshape(-1)``).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import cvxpy.settings as cvx_settings
import numpy as np
from scipy.spatial.transform import Rotation

from .controllers.base import Command, Rotate, Translate
from .goals import Goal
from .lp import RANK_RTOL, SPAN_RTOL, matrix_rank
from .model import SwarmState

#: Words used in :attr:`OptimalSolution.status` (the runs table's ``solver_status``).
STATUSES = ("optimal", "optimal_inaccurate", "infeasible", "solver_error")
#: How the plan was found (:attr:`OptimalSolution.method`).
METHODS = ("none", "closed_form", "two_agent", "single_vector", "sdp")
MODES = ("exact", "closest")
SOLVERS = ("CLARABEL", "SCS")

#: A plan is accepted when the simulator's end state has ``|C x - d|`` (exact mode), or
#: ``|C x - d|`` minus the least reachable one (closest mode), at most this times
#: ``max(1, |d - C x0|)``.
ACCEPT_RTOL = 1e-8
#: SDP eigenvalues at or below this fraction of the largest are dropped (no segment).
ZERO_FRACTION = 1e-9

_VERTICES = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]])

_SOLVER_STATUS = {
    cvx_settings.OPTIMAL: "optimal",
    cvx_settings.OPTIMAL_INACCURATE: "optimal_inaccurate",
}  # anything else is a failure of the solver: the constraints were checked feasible first


# --- quaternions and conv SO(3) ----------------------------------------------------------


def _build_quaternion_map() -> np.ndarray:
    A = np.zeros((3, 3, 4, 4))
    x, y, z, w = range(4)  # scalar-last
    entries = {
        (0, 0): [(w, w, 1), (x, x, 1), (y, y, -1), (z, z, -1)],
        (1, 1): [(w, w, 1), (x, x, -1), (y, y, 1), (z, z, -1)],
        (2, 2): [(w, w, 1), (x, x, -1), (y, y, -1), (z, z, 1)],
        (0, 1): [(x, y, 2), (z, w, -2)], (1, 0): [(x, y, 2), (z, w, 2)],
        (0, 2): [(x, z, 2), (y, w, 2)], (2, 0): [(x, z, 2), (y, w, -2)],
        (1, 2): [(y, z, 2), (x, w, -2)], (2, 1): [(y, z, 2), (x, w, 2)],
    }
    for (a, b), terms in entries.items():
        for i, j, c in terms:  # symmetric in (i, j), so vec(Y) may be row- or column-major
            A[a, b, i, j] += 0.5 * c
            A[a, b, j, i] += 0.5 * c
    A.setflags(write=False)
    return A


_A = _build_quaternion_map()


def quaternion_map() -> np.ndarray:
    """``A`` of shape ``(3, 3, 4, 4)``: ``R(q)_ab = sum_ij A[a, b, i, j] q_i q_j`` for a unit
    scalar-last quaternion ``q = (x, y, z, w)``, i.e. ``R(q) = A(q q^T)`` with A linear.

    Uses ``1 = x^2 + y^2 + z^2 + w^2`` on the diagonal (``R_00 = w^2 + x^2 - y^2 - z^2``), so
    A is homogeneous; ``A(I) = 0`` and ``tr(q q^T) = 1``. ``A[a, b]`` is symmetric.
    """
    return _A


def rotation_from_gram(Y: np.ndarray) -> np.ndarray:
    """``A(Y)`` for a symmetric 4x4 ``Y``: a rotation when ``Y = q q^T`` with ``|q| = 1``,
    an element of ``tr(Y) conv SO(3)`` when Y is PSD."""
    Y = np.asarray(Y, dtype=float)
    if Y.shape != (4, 4):
        raise ValueError(f"Expected Y to have shape (4, 4), got {Y.shape}")
    return np.einsum("abij,ij->ab", _A, Y)


def _check_matrix(S) -> np.ndarray:
    S = np.asarray(S, dtype=float)
    if S.shape != (3, 3):
        raise ValueError(f"Expected S to have shape (3, 3), got {S.shape}")
    if not np.all(np.isfinite(S)):
        raise ValueError("Expected a finite S, got NaN or inf")
    return S


def special_svd(S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(U, s~, W)`` with ``S = U diag(s~) W^T``, U and W proper rotations and
    ``s~ = (s1, s2, sign(det S) s3)``, ``s1 >= s2 >= s3 >= 0``."""
    S = _check_matrix(S)
    U, s, Wt = np.linalg.svd(S)
    W = Wt.T
    s = s.copy()
    if np.linalg.det(U) < 0:
        U[:, 2] = -U[:, 2]
        s[2] = -s[2]
    if np.linalg.det(W) < 0:
        W[:, 2] = -W[:, 2]
        s[2] = -s[2]
    return U, s, W


def minimum_time(S) -> float:
    """``T*(S) = s1 + s2 - sign(det S) s3``: the least total time of any plan whose integrated
    rotation ``sum_j t_j R_j`` is S (the gauge of conv SO(3))."""
    _, s, _ = special_svd(S)
    return float(s[0] + s[1] - s[2])


# --- plans -------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Plan:
    """Absolute orientations ``rotations`` ``(k, 3, 3)``, each held for ``durations[k]`` ``(k,)``.

    ``integrated_rotation = sum_k t_k R_k``; ``total_time = sum_k t_k``.
    """

    rotations: np.ndarray
    durations: np.ndarray

    @property
    def segments(self) -> int:
        return len(self.durations)

    @property
    def total_time(self) -> float:
        return float(np.sum(self.durations))

    @property
    def integrated_rotation(self) -> np.ndarray:
        return np.einsum("k,kab->ab", self.durations, self.rotations) if self.segments else np.zeros((3, 3))

    def commands(self, orientation: np.ndarray, k: int) -> list[Command]:
        """Segment ``k`` from the current ``orientation``: the body-frame rotation that lands on
        ``rotations[k]`` (``R_now (R_now^T R_k) = R_k``), then the translation."""
        return [Rotate(orientation.T @ self.rotations[k]), Translate(float(self.durations[k]))]


EMPTY_PLAN = Plan(np.zeros((0, 3, 3)), np.zeros(0))


def tetrahedron_plan(S) -> Plan:
    """The closed-form minimum-time plan for S: at most three rotations ``U diag(d_k) W^T``
    (``d_k`` vertices of the tetrahedron, det 1) held for ``t_k`` with ``sum t_k = T*(S)``.

    Segments of zero duration are left out (``S = T I`` is one segment; ``S = 0`` none).
    """
    U, s, W = special_svd(S)
    durations = 0.5 * np.array([s[0] + s[1], s[0] - s[2], s[1] - s[2]])
    keep = durations > 1e-15 * max(durations.max(initial=0.0), 0.0)
    keep &= durations > 0.0
    rotations = np.stack([U @ np.diag(d) @ W.T for d in _VERTICES[:3]])
    return Plan(rotations[keep], durations[keep])


def _orthonormal(u: np.ndarray) -> np.ndarray:
    """A unit vector orthogonal to ``u``."""
    e = np.eye(3)[int(np.argmin(np.abs(u)))]
    p = np.cross(u, e)
    return p / np.linalg.norm(p)


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The least rotation taking the unit vector ``a`` to the unit vector ``b``."""
    axis = np.cross(a, b)
    sine, cosine = np.linalg.norm(axis), float(a @ b)
    if sine <= 1e-15:
        if cosine > 0:
            return np.eye(3)
        return Rotation.from_rotvec(np.pi * _orthonormal(a)).as_matrix()
    return Rotation.from_rotvec(axis / sine * np.arctan2(sine, cosine)).as_matrix()


def _skew(a: np.ndarray) -> np.ndarray:
    x, y, z = a
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def least_turn_rotation(u, w, orientation=None) -> np.ndarray:
    """The rotation R with ``R u`` along ``w`` nearest to ``orientation`` (default I), i.e.
    maximizing ``tr(orientation^T R)``: the least turn from the current orientation.

    These rotations are ``Rot(w, phi) R0`` for any one of them ``R0``; the trace is
    ``a + b sin phi - c cos phi``, maximal at ``phi = atan2(b, -c)``.
    """
    u = np.asarray(u, dtype=float)
    w = np.asarray(w, dtype=float)
    R_now = np.eye(3) if orientation is None else np.asarray(orientation, dtype=float)
    u_hat, w_hat = u / np.linalg.norm(u), w / np.linalg.norm(w)
    R0 = _align(u_hat, w_hat)
    K = _skew(w_hat)
    B = R0 @ R_now.T
    b, c = float(np.trace(K @ B)), float(np.trace(K @ K @ B))
    phi = float(np.arctan2(b, -c)) if abs(b) + abs(c) > 1e-15 else 0.0
    return Rotation.from_rotvec(phi * w_hat).as_matrix() @ R0


@dataclass(frozen=True, eq=False)
class MeetingCircle:
    """The fastest single-segment meeting points of two agents: the circle with ``centre``,
    unit ``normal`` (along ``x2 - x1``) and ``radius``; ``point`` is the one chosen (least turn
    from the current orientation) and ``time`` is ``|x1 - x2| / |v1 - v2|``.

    With several segments in the same total time (rotations that all map ``v1 - v2`` alike)
    the meeting point can be anywhere on the disc that this circle bounds.
    """

    centre: np.ndarray
    normal: np.ndarray
    radius: float
    point: np.ndarray
    time: float

    def at(self, angle: float) -> np.ndarray:
        """The point of the circle at ``angle`` from ``point`` about ``normal``."""
        return self.centre + Rotation.from_rotvec(angle * self.normal).as_matrix() @ (self.point - self.centre)


def two_agent_meeting(x1, x2, v1, v2, orientation=None) -> tuple[Plan, MeetingCircle | None]:
    """Fastest meeting of two agents in space (body thrusts ``v1``, ``v2``).

    ``S (v1 - v2) = x2 - x1`` and ``{S d : S in T conv SO(3)}`` is the ball of radius
    ``T |d|``, so ``T* = |x1 - x2| / |v1 - v2|`` with one segment: a rotation R with
    ``R (v1 - v2)`` along ``x2 - x1``, held for T*. R is free about the axis ``x2 - x1``, so
    the meeting points ``x1 + T* R v1`` form a circle about that axis; the rule here picks
    the least turn from ``orientation`` (:func:`least_turn_rotation`). Raises ValueError for
    identical thrusts (they never meet) unless the agents coincide (empty plan, no circle).
    """
    x1, x2, v1, v2 = (np.asarray(a, dtype=float) for a in (x1, x2, v1, v2))
    gap, dv = x2 - x1, v1 - v2
    distance, speed = float(np.linalg.norm(gap)), float(np.linalg.norm(dv))
    if distance == 0.0:
        return EMPTY_PLAN, None
    if speed <= 1e-12 * max(np.linalg.norm(v1), np.linalg.norm(v2)):
        raise ValueError(f"Expected different thrust vectors, got v1 = v2 = {v1.tolist()}: "
                         f"the agents keep their separation and never meet")
    T = distance / speed
    R = least_turn_rotation(dv, gap, orientation)
    normal = gap / distance
    along = R @ v1
    axial = float(normal @ along)
    centre = x1 + T * axial * normal
    radius = T * float(np.linalg.norm(along - axial * normal))
    circle = MeetingCircle(centre, normal, radius, x1 + T * along, T)
    return Plan(R[None], np.array([T])), circle


# --- the goal as linear equations on S ---------------------------------------------------


def goal_map(goal: Goal, thrust: np.ndarray) -> np.ndarray:
    """``G`` of shape ``(m, 9)``: ``C x_end = C x0 + G vec(S)`` with ``x_end,i = x0,i + S v_i``
    (body thrust ``v_i``, ``vec`` row-major). Realizing the goal is ``G vec(S) = d - C x0``."""
    thrust = np.asarray(thrust, dtype=float)
    n = thrust.shape[0]
    # (x_end - x0)_{i,a} = sum_b S_ab V_ib: L[(i, a), (a', b)] = delta_{a a'} V_ib.
    L = np.einsum("ib,ac->iacb", thrust, np.eye(3)).reshape(3 * n, 9)
    return goal.C @ L


@dataclass(frozen=True)
class Reachability:
    """``G s = b`` against the span of G: ``basis`` ``(m, r)`` spans the range of G,
    ``floor = |b - P b|`` is the least reachable ``|C x - d|`` (P the projection)."""

    rank: int
    basis: np.ndarray
    floor: float

    def reachable(self, b: np.ndarray) -> bool:
        return self.floor <= SPAN_RTOL * float(np.linalg.norm(b))


def reachability(G: np.ndarray, b: np.ndarray) -> Reachability:
    """The rank of G and the least-squares residual of ``b`` against its range (DESIGN.md section 5)."""
    U, s, _ = np.linalg.svd(G, full_matrices=False)
    r = int(np.sum(s > RANK_RTOL * s[0])) if s.size and s[0] > 0 else 0
    basis = U[:, :r]
    outside = b - basis @ (basis.T @ b)
    return Reachability(r, basis, float(np.linalg.norm(outside)))


# --- the SDP -----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SDPSolution:
    """One SDP solve: ``status`` in :data:`STATUSES`, ``Y`` (None without a solution), the
    optimum ``value = tr Y`` (nan without), the ``solver`` that answered and why in words."""

    status: str
    Y: np.ndarray | None
    value: float
    solver: str
    message: str
    solve_seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.Y is not None


class TimeSDP:
    """``minimize tr Y  s.t.  Y PSD 4x4,  P vec(Y) = b`` for ``P`` of shape ``(rows, 16)``.

    One cvxpy problem per row count, built once with Parameters (DPP); :meth:`solve_map`
    takes the goal's ``G`` ``(m, 9)`` and ``b``, keeps the part of ``b`` in the range of G
    (the caller decides whether the rest may be dropped), scales to ``|b| = 1`` and tries
    ``solver`` then the other of CLARABEL and SCS when the first raises or does not reach
    optimal. Never raises for solver trouble.
    """

    def __init__(self, solver: str = "CLARABEL", **options):
        if solver not in SOLVERS:
            raise ValueError(f"Expected solver to be one of {', '.join(map(repr, SOLVERS))}, got {solver!r}")
        self.solver, self.options = solver, options
        self._problems: dict[int, tuple[cp.Problem, cp.Parameter, cp.Parameter, cp.Variable]] = {}
        self.solves = 0

    def _problem(self, rows: int):
        if rows not in self._problems:
            Y = cp.Variable((4, 4), PSD=True, name="Y")
            P = cp.Parameter((rows, 16), name="P")
            b = cp.Parameter(rows, name="b")
            problem = cp.Problem(cp.Minimize(cp.trace(Y)), [P @ cp.vec(Y, order="C") == b])
            self._problems[rows] = (problem, P, b, Y)
        return self._problems[rows]

    def _options(self, solver: str) -> dict:
        if solver == "SCS":
            defaults = {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iters": 200000}
        else:  # Clarabel's defaults are 1e-8; these 4x4 problems reach 1e-10 at no extra cost
            defaults = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
        return {**defaults, **(self.options if solver == self.solver else {})}

    def solve(self, P: np.ndarray, b: np.ndarray) -> SDPSolution:
        """Solve ``P vec(Y) = b`` (``P`` of shape ``(rows, 16)``, rows >= 1) as given."""
        P = np.asarray(P, dtype=float)
        b = np.asarray(b, dtype=float)
        if P.ndim != 2 or P.shape[1] != 16 or b.shape != (P.shape[0],) or P.shape[0] < 1:
            raise ValueError(f"Expected P of shape (rows, 16) with rows >= 1 and b of shape (rows,), "
                             f"got {P.shape} and {b.shape}")
        problem, P_par, b_par, Y = self._problem(P.shape[0])
        P_par.value, b_par.value = P, b
        self.solves += 1
        started = time.perf_counter()
        notes = []
        for solver in (self.solver, *(s for s in SOLVERS if s != self.solver)):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # "solution may be inaccurate": the status says so
                    problem.solve(solver=solver, **self._options(solver))
            except Exception as exc:  # cp.error.SolverError and anything a solver raises: data
                notes.append(f"{solver} failed: {type(exc).__name__}: {exc}")
                continue
            status = _SOLVER_STATUS.get(problem.status, "solver_error")
            if status == "solver_error" or Y.value is None or not np.all(np.isfinite(Y.value)):
                notes.append(f"{solver} stopped with status {problem.status}")
                continue
            Yv = 0.5 * (Y.value + Y.value.T)
            message = f"{solver} {problem.status}: tr Y = {float(np.trace(Yv)):.9g}"
            if notes:
                message = "; ".join(notes) + f"; fell back to {message}"
            return SDPSolution(status, Yv, float(np.trace(Yv)), solver, message, time.perf_counter() - started)
        return SDPSolution("solver_error", None, float("nan"), self.solver, "; ".join(notes),
                           time.perf_counter() - started)

    def solve_map(self, G: np.ndarray, b: np.ndarray, basis: np.ndarray | None = None) -> SDPSolution:
        """Least ``tr Y`` with ``Q^T G vec(A(Y)) = Q^T b`` for ``Q`` an orthonormal basis of the
        range of ``G`` (``basis``, computed when None): exactly ``G vec(S) = b`` when ``b`` is in
        that range, its least-squares projection otherwise."""
        G = np.asarray(G, dtype=float)
        b = np.asarray(b, dtype=float)
        Q = reachability(G, b).basis if basis is None else basis
        P = Q.T @ G @ _A.reshape(9, 16)
        rhs = Q.T @ b
        scale = float(np.linalg.norm(rhs))
        if scale == 0.0:
            return SDPSolution("optimal", np.zeros((4, 4)), 0.0, "none", "nothing to move: Y = 0")
        solution = self.solve(P, rhs / scale)
        if not solution.ok:
            return solution
        return SDPSolution(solution.status, solution.Y * scale, solution.value * scale, solution.solver,
                           solution.message, solution.solve_seconds)


def gram_plan(Y: np.ndarray) -> Plan:
    """At most four rotations from ``Y = sum_k l_k q_k q_k^T`` (eigendecomposition): ``R(q_k)``
    held for ``l_k``; eigenvalues at or below ``ZERO_FRACTION`` of the largest are dropped."""
    Y = np.asarray(Y, dtype=float)
    values, vectors = np.linalg.eigh(0.5 * (Y + Y.T))
    top = values.max(initial=0.0)
    keep = values > ZERO_FRACTION * top if top > 0 else np.zeros(len(values), dtype=bool)
    order = np.flatnonzero(keep)[::-1]  # largest first
    if len(order) == 0:
        return EMPTY_PLAN
    rotations = Rotation.from_quat(vectors[:, order].T).as_matrix()
    return Plan(rotations, values[order].copy())


def refine(plan: Plan, G: np.ndarray, target: np.ndarray, iterations: int = 8) -> Plan:
    """Newton-polish a plan so that ``G vec(sum_k t_k R_k) = target`` to round-off.

    The SDP meets its equations to the solver's tolerance (about 1e-9 relative). Each
    Gauss-Newton step moves every rotation by ``exp([w_k]x)`` and every duration by
    ``dt_k``, the least-norm change that solves the linearized equations (``2 + 4k`` unknowns
    against at most 9 equations, so it converges quadratically); the total time moves by as
    much as the residual, i.e. within the solver's tolerance. Returns the input plan if a
    step does not reduce the residual or would make a duration non-positive.
    """
    if plan.segments == 0:
        return plan
    rotations, durations = plan.rotations.copy(), plan.durations.copy()

    def residual(R, t):
        return target - G @ np.einsum("k,kab->ab", t, R).reshape(-1)

    r = residual(rotations, durations)
    best = float(np.linalg.norm(r))
    generators = np.array([_skew(e) for e in np.eye(3)])
    for _ in range(iterations):
        if best <= 1e-15 * max(1.0, float(np.linalg.norm(target))):
            break
        columns = []
        for R, t in zip(rotations, durations):
            columns += [G @ (t * (E @ R)).reshape(-1) for E in generators]
            columns.append(G @ R.reshape(-1))
        J = np.stack(columns, axis=1)
        step = np.linalg.lstsq(J, r, rcond=None)[0].reshape(-1, 4)
        new_R = np.einsum("kab,kbc->kac", Rotation.from_rotvec(step[:, :3]).as_matrix(), rotations)
        new_t = durations + step[:, 3]
        if np.any(new_t <= 0.0):
            break
        new_r = residual(new_R, new_t)
        if float(np.linalg.norm(new_r)) >= best:
            break
        rotations, durations, r, best = new_R, new_t, new_r, float(np.linalg.norm(new_r))
    return Plan(rotations, durations)


# --- everything for a state and a goal ---------------------------------------------------


@dataclass(frozen=True, eq=False)
class OptimalSolution:
    """The minimum-time plan for one problem, or why there is none.

    * ``status``: ``optimal`` / ``optimal_inaccurate`` (a usable, verified plan), ``infeasible``
      (unreachable in exact mode), ``solver_error`` (the SDP failed, or the simulator's end
      state missed the goal: the plan was rejected);
    * ``method``: ``closed_form`` (the goal fixes S), ``two_agent`` (two agents meeting,
      ``T* = |x_i - x_j| / |v_i - v_j|``), ``single_vector`` (another goal that is one vector
      equation ``S u = w``, e.g. one agent to a point: ``T* = |w| / |u|``), ``sdp``, or ``none``
      (nothing to move, or unreachable);
    * ``optimal_time``: T* of the (projected, in closest mode) goal; ``plan`` sums to it;
    * ``floor``: the least ``|C x - d|`` any plan can reach (0 when reachable);
    * ``residual``: ``|C x - d|`` after the simulator executed the plan (the floor when
      infeasible); ``circle``: the two-agent meeting circle.
    """

    status: str
    method: str
    plan: Plan | None
    optimal_time: float | None
    floor: float
    residual: float | None
    message: str
    solver: str | None = None
    circle: MeetingCircle | None = None
    integrated_rotation: np.ndarray | None = None
    solve_seconds: float = field(default=0.0, compare=False)

    @property
    def ok(self) -> bool:
        return self.plan is not None


@dataclass(frozen=True)
class SingleVector:
    """A goal that is one vector equation ``S u = w`` (``u = sum_i c_i v_i``): one agent to a
    point, two agents meeting (``mean``/``agent`` for two, ``pair`` for any number).
    ``pair`` holds the two agents ``(i, j)``, ``i < j``, when ``c`` is ``e_i - e_j`` up to scale and
    ``d = 0`` (a meeting)."""

    u: np.ndarray
    w: np.ndarray
    pair: tuple[int, int] | None


def single_vector(goal: Goal, state: SwarmState) -> SingleVector | None:
    """:class:`SingleVector` when ``C = D kron I_3`` with ``D`` of rank 1 (``D = a c^T``), else None.

    Then ``C x_end = d`` reads ``a (sum_i c_i (x_i + S v_i)) = d``, i.e. ``S u = w`` with
    ``w = a^T d / |a|^2 - sum_i c_i x_i`` (consistent when the goal is reachable).
    """
    C = goal.C
    if C.shape[0] % 3:
        return None
    D = C[0::3, 0::3]
    if not np.array_equal(C, np.kron(D, np.eye(3))):
        return None
    U, sigma, Wt = np.linalg.svd(D)
    if sigma.size == 0 or sigma[0] == 0 or (sigma.size > 1 and sigma[1] > RANK_RTOL * sigma[0]):
        return None
    a, c = U[:, 0] * sigma[0], Wt[0]
    u = c @ state.thrust
    w = a @ goal.d.reshape(-1, 3) / float(a @ a) - c @ state.positions
    support = np.flatnonzero(np.abs(c) > RANK_RTOL * np.abs(c).max())
    pair = None
    if len(support) == 2 and abs(c[support[0]] + c[support[1]]) <= RANK_RTOL * abs(c[support[0]]) \
            and not np.any(goal.d):
        pair = (int(support[0]), int(support[1]))  # S (v_i - v_j) = x_j - x_i is the same equation for (j, i)
    return SingleVector(u, w, pair)


def _reason(goal: Goal, state: SwarmState, reach: Reachability, b: np.ndarray) -> str:
    thrust_rank = matrix_rank(state.thrust)
    equations = matrix_rank(goal.C)
    why = (f"{goal.n_agents} agents with this goal need {equations} independent position equations; the "
           f"shared rotation controls {reach.rank} of them here (rank G = {reach.rank}, "
           f"{3 * thrust_rank} position DOF from {thrust_rank} independent thrust vectors, eq. 14)")
    if thrust_rank < min(3, goal.n_agents):
        why += "; the thrust vectors are linearly dependent (e.g. parallel)"
    return (f"unreachable: {why}; the least-squares residual of the reachable set is "
            f"|C x - d| = {reach.floor:.6g} (now {np.linalg.norm(b):.6g}); mode 'closest' plans the "
            f"least-time way to it")


def execute(state: SwarmState, goal: Goal, plan: Plan) -> np.ndarray:
    """Positions after :func:`swarmctl.simulate.simulate` executed ``plan`` from ``state``."""
    from .simulate import StopRule, simulate

    replay = _Replay(plan)
    result = simulate(state, goal, replay, StopRule(tol=0.0, max_steps=plan.segments + 1),
                      np.random.default_rng(0))
    return result.positions[-1]


class _Replay:
    """Plays a :class:`Plan` back, one segment per step."""

    name = "optimal_replay"
    open_loop = True

    def __init__(self, plan: Plan):
        self.plan = plan

    def reset(self, state, goal, rng) -> None:
        self._next = 0

    def __call__(self, state, goal) -> list[Command]:
        if self._next >= self.plan.segments:
            return []
        self._next += 1
        return self.plan.commands(state.orientation, self._next - 1)


def _check(state: SwarmState, goal: Goal, mode: str, method: str) -> None:
    if not isinstance(state, SwarmState):
        raise TypeError(f"Expected a SwarmState, got {type(state).__name__}")
    if state.dim != 3:
        raise ValueError(f"Expected a 3D swarm for the optimal planner, got dim {state.dim}")
    if (goal.n_agents, goal.dim) != (state.n_agents, state.dim):
        raise ValueError(f"Expected a goal for {state.n_agents} agents in 3D, got one for {goal.n_agents} "
                         f"agents in {goal.dim}D")
    if mode not in MODES:
        raise ValueError(f"Expected mode to be one of {', '.join(map(repr, MODES))}, got {mode!r}")
    if method not in ("auto", "sdp"):
        raise ValueError(f"Expected method 'auto' or 'sdp', got {method!r}")


def solve(state: SwarmState, goal: Goal, mode: str = "exact", solver: str | TimeSDP = "CLARABEL",
          method: str = "auto", verify: bool = True) -> OptimalSolution:
    """The minimum-time plan from ``state`` to ``goal`` (absolute orientations).

    ``mode='exact'`` reaches the goal or reports ``infeasible`` with the least-squares
    residual of the reachable set; ``mode='closest'`` reaches the least residual, in the
    least time. ``method='auto'`` uses the closed form when the goal fixes S (rank G = 9)
    and when it is one vector equation (:func:`single_vector`), the SDP otherwise; ``method='sdp'`` always solves the SDP.
    ``solver`` is CLARABEL or SCS (the other is the fallback), or a :class:`TimeSDP` to reuse.
    With ``verify`` the simulator executes the plan and it is accepted only when the end
    residual is within ``ACCEPT_RTOL`` (else status ``solver_error``, no plan).
    """
    _check(state, goal, mode, method)
    sdp = solver if isinstance(solver, TimeSDP) else TimeSDP(solver)
    started = time.perf_counter()
    b = goal.error(state.positions)
    norm_b = float(np.linalg.norm(b))
    G = goal_map(goal, state.thrust)
    reach = reachability(G, b)

    def done(status, method_, plan, T, message, solver_name=None, circle=None, S=None):
        residual = reach.floor if plan is None else None
        if plan is not None and verify:
            end = execute(state, goal, plan)
            residual = float(np.linalg.norm(goal.error(end)))
            target = reach.floor if mode == "closest" else 0.0
            tolerance = ACCEPT_RTOL * max(1.0, norm_b)
            if abs(residual - target) > tolerance:
                return OptimalSolution(
                    "solver_error", method_, None, T, reach.floor, residual,
                    f"plan rejected: the simulator's end state has |C x - d| = {residual:.3g}, expected "
                    f"{target:.3g} within {tolerance:.3g} ({message})", solver_name, circle, S,
                    time.perf_counter() - started)
        return OptimalSolution(status, method_, plan, T, reach.floor, residual, message, solver_name, circle, S,
                               time.perf_counter() - started)

    if norm_b == 0.0:
        return done("optimal", "none", EMPTY_PLAN, 0.0, "already at the goal: T* = 0, empty plan",
                    S=np.zeros((3, 3)))
    if not reach.reachable(b) and mode == "exact":
        return done("infeasible", "none", None, None, _reason(goal, state, reach, b))
    note = "" if reach.reachable(b) else (f"closest reachable configuration, least-squares residual "
                                          f"|C x - d| = {reach.floor:.6g}; ")
    if reach.rank == 0:  # nothing can move the goal's error (e.g. two identical thrusts)
        return done("optimal", "none", EMPTY_PLAN, 0.0, note + "no rotation changes |C x - d|: empty plan",
                    S=np.zeros((3, 3)))
    target = reach.basis @ (reach.basis.T @ b)  # b itself when reachable
    if method == "auto" and reach.rank == 9:
        S = np.linalg.lstsq(G, target, rcond=None)[0].reshape(3, 3)
        T = minimum_time(S)
        plan = tetrahedron_plan(S)
        return done("optimal", "closed_form", plan, T,
                    note + f"closed form: the goal fixes S; T* = s1 + s2 - sign(det S) s3 = {T:.9g}, "
                    f"{plan.segments} segments (tetrahedron face)", S=S)
    single = single_vector(goal, state) if method == "auto" and reach.reachable(b) else None
    if single is not None and single.pair is not None:
        i, j = single.pair  # S (v_i - v_j) = x_j - x_i
        plan, circle = two_agent_meeting(state.positions[i], state.positions[j], state.thrust[i], state.thrust[j],
                                         state.orientation)
        return done("optimal", "two_agent", plan, plan.total_time,
                    f"agents {i} and {j} meet fastest: T* = |x{i} - x{j}| / |v{i} - v{j}| = {plan.total_time:.9g}, "
                    f"one segment; meeting circle centre {np.round(circle.centre, 6).tolist()}, radius "
                    f"{circle.radius:.6g} (point chosen by the least turn)", circle=circle,
                    S=plan.integrated_rotation)
    if single is not None:  # S u = w: |S u| <= T |u| on T conv SO(3), attained by one rotation
        T = float(np.linalg.norm(single.w) / np.linalg.norm(single.u))
        R = least_turn_rotation(single.u, single.w, state.orientation)
        plan = Plan(R[None], np.array([T]))
        return done("optimal", "single_vector", plan, T,
                    f"one vector equation S u = w: T* = |w| / |u| = {T:.9g}, one segment (least turn)",
                    S=plan.integrated_rotation)
    solution = sdp.solve_map(G, target, reach.basis)
    if not solution.ok:
        return done("solver_error", "sdp", None, None, f"SDP failed: {solution.message}", solution.solver)
    plan = refine(gram_plan(solution.Y), G, target)
    return done(solution.status, "sdp", plan, solution.value,
                note + f"SDP (rank G = {reach.rank}): {solution.message}; {plan.segments} segments",
                solution.solver, S=rotation_from_gram(solution.Y))


def optimal_time(state: SwarmState, goal: Goal, solver: str | TimeSDP = "CLARABEL") -> float | None:
    """T* from ``state`` to ``goal`` (closed form where it applies, else the SDP), or None when
    the goal is unreachable or the solver failed. Does not execute anything."""
    solution = solve(state, goal, "exact", solver, verify=False)
    return solution.optimal_time if solution.status in ("optimal", "optimal_inaccurate") else None
