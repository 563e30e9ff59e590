"""The one controller signature shared by every controller family.

A controller is told the current state and the goal and answers with the commands
of one control step; the simulator applies them exactly and records one row. This
is the whole protocol (compare Gymnasium's ``reset``/``step``)::

    controller.reset(state, goal, rng)        # once per run, with the run's generator
    commands = controller(state, goal)        # once per step; [] means "nothing left to do"
    report = controller.report(result)        # once at the end: a ControllerReport or None

The engine advances every run as part of a batch (a single run is a batch of one), and asks
a batch's runs for their step through the class: ``type(controller).decide(controllers, state,
goal)``, with the runs on the leading axis of ``state`` and ``goal``. By default that asks each
run's controller in turn (Gymnasium's ``SyncVectorEnv``); a controller overrides it to decide
for all runs at once, an optimisation it opts into (``docs/batching.md``).

Open-loop planners (``open_loop = True``) return their segments one step at a time
and are not stopped early by the convergence or stall rules; feedback controllers
recompute from the state they are given. Controllers never mutate the state and do
no I/O. Where a controller cannot work (a planar swarm for a planner that samples 3D
rotations, say) it says so in :meth:`Controller.problems`, which the spec loader and
:meth:`Controller.check` both use, so the rule is written once.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self

import numpy as np

from swarmctl.core.commands import Command, Hold
from swarmctl.core.goals import Goal
from swarmctl.core.numerics import NumericalError
from swarmctl.core.swarm import SwarmState

from .settings import ControllerSettings

#: The fields every controller's settings share: its run's stop rule, not its options.
STOP_FIELDS = set(ControllerSettings.model_fields)

#: A problem with a controller's use: the spec key it belongs to and what is wrong.
SettingsProblem = tuple[tuple[str, ...], str]

#: The step of a batch of runs (:meth:`Controller.decide`): one ``Hold`` over the batch axis, or
#: per run its commands or the ``NumericalError`` its controller raised.
Decision = Hold | list[list[Command] | NumericalError]


@dataclass(frozen=True)
class ControllerReport:
    """What a controller adds to a finished run.

    ``status``/``message`` replace the stop rule's when set (an LP that is
    ``infeasible`` says so and why); ``metrics`` become typed columns of the runs
    table (each controller declares its columns in its registration,
    :mod:`swarmctl.control.registry`).
    """

    status: str | None = None
    message: str | None = None
    metrics: Mapping[str, float | int | str | None] = field(default_factory=dict)


class Controller(ABC):
    """What every controller implements: ``name``, :meth:`reset` and :meth:`__call__`.

    A kind's options are the fields of its ``Settings`` model (its spec section), and nowhere
    else: it is built from a validated instance, ``config`` (``Greedy(GreedySettings(...))``, or
    ``Greedy.of(solver="exact")``, which validates keywords through the model).

    Declared here with their defaults, so nothing is looked up by ``getattr``:

    * ``open_loop`` (False): a plan that runs to its end, never stopped early;
    * ``dims`` ((2, 3)): the swarm dimensions it works in;
    * :meth:`problems`: further rules between its settings and the swarm or goal;
    * :meth:`warm_up`: one-off work of a process (imports) that no run should be timed with;
    * :meth:`report` (None): metrics and a status of its own for the finished run.
    """

    name: ClassVar[str]
    open_loop: ClassVar[bool] = False
    dims: ClassVar[tuple[int, ...]] = (2, 3)
    #: What it is called in messages, e.g. "the LP planner".
    title: ClassVar[str] = "this controller"
    #: Why it needs the dimensions it needs, for messages, e.g. "it samples 3D rotations".
    dims_reason: ClassVar[str] = ""
    #: The settings model of this kind; None for a controller made in code only (a test's).
    Settings: ClassVar[type[ControllerSettings] | None] = None
    config: ControllerSettings | None = None

    def __init__(self, config: ControllerSettings | None = None):
        self.config = config if config is not None or self.Settings is None else self.of().config

    @classmethod
    def of(cls, **options: Any) -> Self:
        """With ``options`` validated by ``Settings`` (a ValidationError names a bad one)."""
        if cls.Settings is None:
            raise TypeError(f"Expected a controller with a Settings model, got {cls.__name__}")
        return cls(cls.Settings.model_validate({"kind": cls.name, **options}))

    @classmethod
    def problems(cls, n_agents: int, dim: int, goal_kind: str | None,
                 settings: Mapping[str, Any]) -> list[SettingsProblem]:
        """Why this controller cannot run on ``n_agents`` agents in ``dim`` D towards a goal of
        ``goal_kind`` with these settings (the spec's ``controller`` section as plain data);
        keys are relative to the spec's root. Empty when it can."""
        if dim not in cls.dims:
            from .registry import kinds  # the registry imports this module

            fits = ", ".join(name for name, entry in kinds().items() if dim in entry.controller.dims)
            swarms = "planar swarms" if dim == 2 else "3D swarms"
            why = f" ({cls.dims_reason})" if cls.dims_reason else ""
            return [(("controller", "kind"), f"expected a controller for {swarms} ({fits}) with swarm.dim = {dim}, "
                     f"got {cls.name!r}{why}")]
        return []

    def settings(self) -> dict[str, Any]:
        """This controller's options as plain data, as in its spec section without the stop rule
        (``ControllerSettings``' fields), for :meth:`problems`."""
        return {} if self.config is None else self.config.model_dump(mode="json", exclude=STOP_FIELDS)

    def check(self, state: SwarmState, goal: Goal) -> None:
        """Raise ValueError with the first of :meth:`problems` for this state and goal."""
        found = self.problems(state.n_agents, state.dim, goal.kind, self.settings())
        if found:
            raise ValueError(found[0][1][0].upper() + found[0][1][1:])

    def warm_up(self) -> None:  # noqa: B027 - an optional hook: most controllers need none
        """Do the once-per-process work (importing a solver library) before a run is timed,
        so that a run's ``wall_seconds`` is the same whether it is the first or not."""

    @abstractmethod
    def reset(self, state: SwarmState, goal: Goal, rng: np.random.Generator) -> None:
        """Prepare a run from ``state`` towards ``goal``; ``rng`` is the run's controller stream."""

    @abstractmethod
    def __call__(self, state: SwarmState, goal: Goal) -> list[Command]:
        """The commands of the next control step; ``[]`` when there is nothing left to do."""

    @classmethod
    def decide(cls, controllers: Sequence[Self], state: SwarmState, goal: Goal) -> Decision:
        """The next step of runs of this class with equal settings, ``controllers[i]`` being run i's.

        ``state`` and ``goal`` hold the runs on their leading axis (a single run has none:
        ``state.run(0)`` is the state itself). Either return one :class:`Hold` for all runs
        (orientation ``(runs, d, d)``, duration ``(runs,)``), or, as this default does, ask each
        run's controller in turn and return its commands, or the ``NumericalError`` it raised
        (which ends that run ``numerical_error``). An override must give every run the numbers
        its own call would give it, drawing from each run's generator what that call draws.
        """
        decisions: list[list[Command] | NumericalError] = []
        for i, controller in enumerate(controllers):
            try:
                decisions.append(controller(state.run(i), goal.run(i)))
            except NumericalError as exc:  # a matrix it decomposes is not finite (never handed to LAPACK)
                decisions.append(exc)
        return decisions

    def draws_randomness(self) -> bool:
        """Whether a run of it draws from its generator; True unless it knows it never does. Runs
        from the same inputs of a controller that draws nothing are one run (``docs/batching.md``)."""
        return True

    def report(self, result) -> ControllerReport | None:
        """What this controller adds to the finished ``result`` (a ``RunResult``)."""
        return None
