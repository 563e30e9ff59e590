"""The one controller signature shared by every controller family.

A controller is told the current state and the goal and answers with the commands
of one control step; the simulator applies them exactly and records one row. This
is the whole protocol (compare Gymnasium's ``reset``/``step``)::

    controller.reset(state, goal, rng)        # once per run, with the run's generator
    commands = controller(state, goal)        # once per step; [] means "nothing left to do"

Open-loop planners return their segments one step at a time; feedback controllers
recompute from the state they are given. Controllers never mutate the state and do
no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence, Union, runtime_checkable

import numpy as np

from ..goals import Goal
from ..model import SwarmState
from ..rotations import Frame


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
class Revolve:
    """Revolve through ``angle`` about ``axis`` at ``rate`` rad per unit time, translating."""

    axis: np.ndarray
    rate: float
    angle: float
    frame: Frame = "body"


Command = Union[Rotate, Translate, Revolve]


def apply(state: SwarmState, commands: Sequence[Command]) -> SwarmState:
    """Apply commands in order; each is integrated exactly by the model."""
    for command in commands:
        if isinstance(command, Rotate):
            state = state.rotate(command.matrix, command.frame)
        elif isinstance(command, Translate):
            state = state.translate(command.duration)
        elif isinstance(command, Revolve):
            state = state.revolve(command.axis, command.rate, command.angle, command.frame)
        else:
            raise TypeError(f"Expected a Rotate, Translate or Revolve command, got {type(command).__name__}")
    return state


@runtime_checkable
class Controller(Protocol):
    """What every controller implements."""

    name: str

    def reset(self, state: SwarmState, goal: Goal, rng: np.random.Generator) -> None: ...

    def __call__(self, state: SwarmState, goal: Goal) -> list[Command]: ...
