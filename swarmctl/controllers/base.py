"""The one controller signature shared by every controller family.

A controller is told the current state and the goal and answers with the commands
of one control step; the simulator applies them exactly and records one row. This
is the whole protocol (compare Gymnasium's ``reset``/``step``)::

    controller.reset(state, goal, rng)        # once per run, with the run's generator
    commands = controller(state, goal)        # once per step; [] means "nothing left to do"
    report = controller.report(result)        # optional, once at the end (see Report)

Open-loop planners (``open_loop = True``) return their segments one step at a time
and are not stopped early by the convergence or stall rules; feedback controllers
recompute from the state they are given. Controllers never mutate the state and do
no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping, Protocol, Sequence, Union, runtime_checkable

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


@dataclass(frozen=True)
class Report:
    """What a controller adds to a finished run.

    ``status``/``message`` replace the stop rule's when set (an LP that is
    ``infeasible`` says so and why); ``metrics`` become typed columns of the runs
    table (names documented in ``swarmctl.record.tables.METRICS``).
    """

    status: str | None = None
    message: str | None = None
    metrics: Mapping[str, float | int | str | None] = field(default_factory=dict)


def plan_report(*, ok: bool, status: str, failure: str, metrics: dict, plan_time: float | None,
                optimal_time: float | None, describe: Callable[[], str]) -> Report:
    """The report of an open-loop planner: its failure (``infeasible`` ...) becomes the run's
    status and message; a plan adds ``time_ratio`` when the minimum time T* is known and
    ``describe()`` to the message."""
    if ok and optimal_time:
        metrics = {**metrics, "time_ratio": plan_time / optimal_time}
    if not ok:
        return Report(status=status, message=failure, metrics=metrics)
    return Report(status=None, message=describe(), metrics=metrics)


@runtime_checkable
class Controller(Protocol):
    """What every controller implements.

    Optional members: ``open_loop: bool`` (default False) and
    ``report(result: RunResult) -> Report``.
    """

    name: str

    def reset(self, state: SwarmState, goal: Goal, rng: np.random.Generator) -> None: ...

    def __call__(self, state: SwarmState, goal: Goal) -> list[Command]: ...
