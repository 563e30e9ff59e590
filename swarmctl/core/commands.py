"""The commands every controller answers with, and how they change the swarm.

A command is an instantaneous rotation, a translation with the orientation held, a
turn to an absolute orientation held for a while (the step of every feedback controller),
or a revolution at a constant rate; :func:`apply` integrates each exactly with
:class:`swarmctl.core.swarm.SwarmState` (see ``docs/model.md``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarmctl.core.rotations import Frame
from swarmctl.core.swarm import SwarmState


@dataclass(frozen=True)
class Rotate:
    """Instantaneous rotation by ``matrix`` about the body (default) or world axes."""

    matrix: np.ndarray
    frame: Frame = "body"


@dataclass(frozen=True)
class Translate:
    """Hold the orientation for ``duration`` time units."""

    duration: float


@dataclass(frozen=True)
class Hold:
    """Turn instantly to the absolute ``orientation`` and hold it for ``duration`` time units.

    The same as ``Rotate(R.T @ orientation)`` then ``Translate(duration)``, in one pass
    over the agents and without composing rotations. For a batch of runs it holds one
    orientation ``(runs, d, d)`` and one duration ``(runs,)`` per run (``SwarmState.hold``).
    """

    orientation: np.ndarray
    duration: Any  # a float, (runs,) for a batch
    world_thrust: np.ndarray | None = None  # R v_i if the controller computed it (saves a pass)


@dataclass(frozen=True)
class Revolve:
    """Revolve through ``angle`` about ``axis`` at ``rate`` rad per unit time, translating."""

    axis: np.ndarray
    rate: float
    angle: float
    frame: Frame = "body"


Command = Rotate | Translate | Hold | Revolve


def apply(state: SwarmState, commands: Sequence[Command]) -> SwarmState:
    """Apply commands in order; each is integrated exactly by the model."""
    for command in commands:
        if isinstance(command, Hold):
            state = state.hold(command.orientation, command.duration, command.world_thrust)
        elif isinstance(command, Rotate):
            state = state.rotate(command.matrix, command.frame)
        elif isinstance(command, Translate):
            state = state.translate(command.duration)
        elif isinstance(command, Revolve):
            state = state.revolve(command.axis, command.rate, command.angle, command.frame)
        else:
            raise TypeError(f"Expected a Rotate, Translate, Hold or Revolve command, got {type(command).__name__}")
    return state
