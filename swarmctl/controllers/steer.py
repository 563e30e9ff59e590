"""Steer one self-propelled agent to a fixed target (paper §III-A, eq. 4-6).

With world thrust ``w = R v`` and the desired direction ``vhat = (xhat - x) / |xhat - x|``
(eq. 4), rotate about ``k = w x vhat`` (eq. 5) by the angle between them (eq. 6,
``arccos(w . vhat / |w|)``), about the *world* axes, then translate for
``|xhat - x| / |v|``. The angle is computed as ``atan2(|w x vhat|, w . vhat)``, the
same angle without arccos's loss of precision near 0 and pi. Parallel ``w`` needs no
rotation; antiparallel ``w`` turns by pi about an axis perpendicular to ``w``.
In the plane the rotation is ``rot2`` by the signed angle from ``w`` to ``vhat``.
"""

from __future__ import annotations

import numpy as np

from ..goals import Goal
from ..model import SwarmState
from ..rotations import axis_angle, rot2
from .base import Command, Report, Rotate, Translate

#: Below this ``|w x vhat| / |w|`` the axis of eq. (5) is undefined; the direction error
#: of treating the vectors as (anti)parallel is then at most this many radians.
_PARALLEL = 1e-15


def aligning_rotation(w: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The world-frame rotation of eq. (5)-(6) that turns ``w`` towards ``target`` (3D),
    or the planar ``rot2`` (2D). Neither vector needs unit length."""
    w = np.asarray(w, dtype=float)
    target = np.asarray(target, dtype=float)
    wn = w / np.linalg.norm(w)
    tn = target / np.linalg.norm(target)
    if w.shape == (2,):
        return rot2(np.arctan2(wn[0] * tn[1] - wn[1] * tn[0], wn @ tn))
    k = np.cross(wn, tn)
    sine, cosine = np.linalg.norm(k), float(wn @ tn)
    if sine > _PARALLEL:
        # Near antiparallel the rounding of k along w (~eps / sine relative) would tilt the
        # half-turn off target; k is perpendicular to w in exact arithmetic, so project.
        axis = k - (k @ wn) * wn
        return axis_angle(axis, np.arctan2(sine, cosine))
    if cosine > 0:
        return np.eye(3)  # parallel: already pointing at the target
    # Antiparallel: any axis perpendicular to w; use the world axis least aligned with it.
    perpendicular = np.cross(wn, np.eye(3)[np.argmin(np.abs(wn))])
    return axis_angle(perpendicular, np.pi)


class SteerOne:
    """Open-loop single-agent steering: one step ``[Rotate, Translate]``, then ``[]``."""

    name = "steer"
    open_loop = True

    def __init__(self):
        self._plan: list[Command] = []
        self._done = False

    def reset(self, state: SwarmState, goal: Goal, rng: np.random.Generator) -> None:
        if state.n_agents != 1:
            raise ValueError(f"Expected a swarm of 1 agent for single-agent steering (eq. 4-6), "
                             f"got {state.n_agents}")
        if goal.kind != "points":
            raise ValueError(f"Expected goal kind 'points' (a fixed target) for single-agent steering, "
                             f"got {goal.kind!r}")
        target = goal.d.reshape(goal.n_agents, goal.dim)[0]
        offset = target - state.positions[0]
        distance = float(np.linalg.norm(offset))
        self._done = False
        if distance == 0.0:
            self._plan = []
            return
        w = state.world_thrust()[0]
        dR = aligning_rotation(w, offset)
        frame = "world" if state.dim == 3 else "body"  # in the plane both frames agree
        self._plan = [Rotate(dR, frame=frame), Translate(distance / float(np.linalg.norm(state.thrust[0])))]

    def __call__(self, state: SwarmState, goal: Goal) -> list[Command]:
        if self._done:
            return []
        self._done = True
        return list(self._plan)

    def report(self, result) -> Report:
        plan_time = float(self._plan[1].duration) if self._plan else 0.0
        return Report(metrics={"segments": 1 if plan_time > 0 else 0, "plan_time": plan_time,
                               "residual": float(np.sqrt(2.0 * result.final_objective))})
