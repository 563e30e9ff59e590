"""The closed loop: controller -> commands -> exact model -> one recorded row per step, for a batch of runs.

One loop advances every run: :func:`simulate_runs` takes a batch of runs (repetitions of one spec,
``sim.runs``) and advances them together, each with its own stop rule outcome, generators and
recorders; :func:`simulate` is that loop with a batch of one. Each step asks the controllers'
class for the batch's step (``Controller.decide``): one ``Hold`` over the batch axis, or each
run's own commands, applied run by run. A run that stops leaves the batch: it no longer changes
and draws nothing more, so each run's result is what it gives alone, to the bit (``docs/batching.md``).

No I/O happens here; :class:`RunResult` holds arrays, and ``swarmctl.io`` turns them into
Parquet tables and Rerun recordings at the edge. Numerical faults are reported in words (the
``numerical_error`` status), so the loop computes with numpy's overflow warnings off.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from swarmctl.control.base import Controller
from swarmctl.core.commands import Command, Hold, Revolve, Translate, apply
from swarmctl.core.goals import Goal
from swarmctl.core.numerics import NumericalError
from swarmctl.core.rotations import as_quaternion
from swarmctl.core.swarm import SwarmState, world

from .frames import FrameRecorder, Frames, feeds
from .history import History
from .runs import Disturbance, RunInputs, check_runs, identical_inputs
from .stop import NUMERICAL_ERROR, StopRule, duration_fault, numerical_message


@dataclass(frozen=True)
class RunResult:
    """Everything one run produced; entry ``k`` of a series is the state after ``k`` control steps.

    Shapes: ``time, objective, duration`` are ``(steps + 1,)`` and ``orientation`` is
    ``(steps + 1, d, d)``: every step. Per-agent states are in ``frames``: by default
    every step and every agent, so ``positions`` and ``world_thrust`` are
    ``(steps + 1, n, d)``; a run recorded with a stride or a sample of agents
    (:class:`~swarmctl.sim.frames.FrameRecorder`) has fewer rows and says which in
    ``frames.steps`` and ``frames.agents``. ``final`` is the whole final state.
    Row 0 is the initial state (duration 0).
    """

    status: str
    message: str
    time: np.ndarray
    objective: np.ndarray
    duration: np.ndarray
    orientation: np.ndarray
    frames: Frames
    final: SwarmState
    markers: np.ndarray  # static goal points to draw, (k, d)
    metrics: Mapping[str, float | int | str | None] = field(default_factory=dict)  # from the controller

    @property
    def positions(self) -> np.ndarray:
        """Recorded positions ``(frames, agents, d)``; every step and agent by default."""
        return self.frames.positions

    @property
    def world_thrust(self) -> np.ndarray:
        """Recorded world-frame thrust ``R v_i``, shaped like ``positions``."""
        return self.frames.world_thrust

    @property
    def steps(self) -> int:
        return len(self.time) - 1

    @property
    def total_time(self) -> float:
        return float(self.time[-1])

    @property
    def initial_objective(self) -> float:
        return float(self.objective[0])

    @property
    def final_objective(self) -> float:
        return float(self.objective[-1])

    @property
    def n_agents(self) -> int:
        return self.final.n_agents

    @property
    def dim(self) -> int:
        return self.final.dim

    def quaternions(self) -> np.ndarray:
        """Orientation after each step as scalar-last quaternions ``(steps + 1, 4)``."""
        return as_quaternion(self.orientation)


def with_report(result: RunResult, extra) -> RunResult:
    """``result`` with its controller's report (``Controller.report``): its metrics, and its
    status and message unless the run ended ``numerical_error``, which stays."""
    if extra is None:
        return result
    if result.status == NUMERICAL_ERROR:
        return replace(result, metrics=dict(extra.metrics))
    return replace(result, status=extra.status or result.status, message=extra.message or result.message,
                   metrics=dict(extra.metrics))


def _clip_to(commands: list[Command], time_left: float) -> list[Command]:
    """Shorten the translations of one step so that it uses at most ``time_left``."""
    clipped: list[Command] = []
    for command in commands:
        if isinstance(command, (Translate, Hold)):
            duration = min(command.duration, time_left)
            time_left -= duration
            clipped.append(Translate(duration) if isinstance(command, Translate)
                           else Hold(command.orientation, duration, command.world_thrust))
        else:
            clipped.append(command)
    return clipped


def _duration(commands: list[Command]) -> float:
    """Actuation time of one step: its translations and revolutions (rotations take none)."""
    total = 0.0
    for command in commands:
        if isinstance(command, (Translate, Hold)):
            total += command.duration
        elif isinstance(command, Revolve):
            total += abs(command.angle) / command.rate
    return total


_BLAS = None


def _single_threaded_blas():
    """Pin BLAS to one thread for the run: the step's products are ``(n, d) @ (d, d)`` and
    multi-threaded OpenBLAS makes them many times slower at large n (docs/performance.md)."""
    global _BLAS
    if _BLAS is None:
        from threadpoolctl import ThreadpoolController

        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


def simulate(
    state: SwarmState,
    goal: Goal,
    controller: Controller,
    stop: StopRule,
    rng: np.random.Generator,
    on_step: Callable[[int, float], None] | None = None,
    disturbances: Sequence[Disturbance] = (),
    noise_rng: np.random.Generator | None = None,
    recorders: Sequence[FrameRecorder] | None = None,
) -> RunResult:
    """Run ``controller`` from ``state`` until ``stop`` says so: :func:`simulate_runs` of one run.

    ``rng`` is handed to the controller at reset; ``disturbances`` (see
    ``swarmctl.core.disturbances``) act after every step with ``noise_rng``, a separate stream,
    so a run is a pure function of its inputs and the generators' seeds.
    ``on_step(step, objective)``, when given, is called after every step (progress
    display); it must not change anything. ``recorders`` receive the per-agent states
    (default: every step and agent is kept); the result's ``frames`` are those of the
    first, and a run with ``recorders=()`` keeps none (only its final state).
    """
    run = RunInputs(state, goal, controller, stop, rng, tuple(disturbances), noise_rng)
    return simulate_runs([run], on_step, None if recorders is None else [recorders])[0]


def simulate_runs(runs: Sequence[RunInputs], on_step: Callable[[int, float], None] | None = None,
                  recorders: Sequence[Sequence[FrameRecorder]] | None = None,
                  share_identical: bool = True) -> list[RunResult]:
    """Advance ``runs`` together, each until its stop rule says so; one ``RunResult`` each, the one
    it gives alone.

    The runs must be one batch (``sim.runs.check_runs``: one spec, different repetitions).
    ``recorders[i]`` receive run i's per-agent states as the loop passes them (default: every
    step and agent is kept in the result). With ``share_identical``, runs of
    :func:`~swarmctl.sim.runs.identical_inputs` are run once, fed to every run's recorders, and
    copied. ``on_step(step, objective)`` is called after every step with the largest objective
    of the runs still going; it must not change anything.
    """
    if not runs:
        return []
    check_runs(runs)
    if recorders is not None and len(recorders) != len(runs):
        raise ValueError(f"Expected recorders for each of {len(runs)} runs, got {len(recorders)}")
    shared = share_identical and len(runs) > 1 and identical_inputs(runs)
    with _single_threaded_blas(), np.errstate(over="ignore", invalid="ignore"):
        if shared:
            for run in runs[1:]:  # as alone: each controller checks its run
                run.controller.reset(run.state, run.goal, run.rng)
            every = None if recorders is None else [[r for own in recorders for r in own]]
            ended = _advance(runs[:1], every, on_step) * len(runs)
        else:
            ended = _advance(runs, recorders, on_step)
    results = []
    for i, (run, (status, message, final, kept)) in enumerate(zip(runs, ended, strict=True)):
        arrays = {key: value.copy() for key, value in kept.items()} if shared else kept  # each run owns its arrays
        if recorders is None:
            frames = Frames(np.arange(len(arrays["time"]), dtype=np.int64), None, arrays["positions"],
                            world(arrays["thrust"], arrays["orientation"]))
        else:
            frames = recorders[i][0].frames() if recorders[i] else Frames.empty(final.dim)
        result = RunResult(status=status, message=message, time=arrays["time"], objective=arrays["objective"],
                           duration=arrays["duration"], orientation=arrays["orientation"], frames=frames,
                           final=final, markers=run.goal.markers)
        results.append(with_report(result, run.controller.report(result)))
    return results


def _own_step(commands, state: SwarmState, value: float, step: int,
              stop: StopRule) -> tuple[tuple[str, str] | None, SwarmState, float]:
    """One run's step from its own ``commands`` (a list, one ``Hold``, or the ``NumericalError`` its
    controller raised): how the run ends at ``step`` (None: it goes on), its next state, the step's time."""
    if isinstance(commands, Hold):
        commands = [commands]
    elif isinstance(commands, NumericalError):
        return (NUMERICAL_ERROR, numerical_message(step, str(commands))), state, 0.0
    if not commands:
        return stop.plan_complete(value, step), state, 0.0
    if stop.max_time is not None:
        commands = _clip_to(commands, stop.max_time - state.time)
    length = _duration(commands)
    if not math.isfinite(length):
        return (NUMERICAL_ERROR, numerical_message(step, duration_fault(length))), state, 0.0
    return None, apply(state, commands), length


def _advance(runs: Sequence[RunInputs], recorders: Sequence[Sequence[FrameRecorder]] | None,
             on_step: Callable[[int, float], None] | None) -> list[tuple[str, str, SwarmState, dict]]:
    """The loop itself: per run ``(status, message, final state, arrays of every step)``."""
    first = runs[0]
    stop, disturbances, open_loop = first.stop, tuple(first.disturbances), first.controller.open_loop
    decide = type(first.controller).decide
    batched = len(runs) > 1  # a single run carries no run axis: plain floats, as it always did
    state = SwarmState.stack([run.state for run in runs]) if batched else first.state
    goal = Goal.stack([run.goal for run in runs]) if batched else first.goal
    controllers = [run.controller for run in runs]
    noise_rngs: list[Any] = [run.noise_rng for run in runs]  # each a generator where there are disturbances
    own_recorders: Sequence[Sequence[FrameRecorder]] = [()] * len(runs) if recorders is None else recorders
    value: Any = goal.objective(state.positions)  # a float, (runs,) for a batch
    duration: Any = np.zeros(len(runs)) if batched else 0.0
    active = np.arange(len(runs))  # the runs on the leading axis, ascending
    outcome: list = [None] * len(runs)
    history = History(batched, frames=recorders is None)
    step = 0
    ending: dict[int, tuple[str, str]] = {}  # index into active -> how that run ends at this step
    for i, run in enumerate(runs):
        try:
            run.controller.reset(run.state, run.goal, run.rng)
        except NumericalError as exc:  # a plan computed from overflowing inputs
            ending[i] = (NUMERICAL_ERROR, numerical_message(0, str(exc)))

    fed = feeds(own_recorders)

    def leave() -> bool:
        """End the runs of ``ending`` at this step, drop them from the batch; True when none is left."""
        nonlocal state, goal, controllers, noise_rngs, active, value
        for i, (status, message) in ending.items():
            own = state.run(i)
            final = SwarmState(own.positions.copy(), own.thrust.copy(), own.orientation.copy(), own.time) \
                if batched else own
            outcome[active[i]] = (status, message, step, final)
            for recorder in own_recorders[active[i]]:
                if not recorder.wants(step):  # the final state, whatever the stride (fed already if wanted)
                    recorder.add(step, final)
        if len(ending) == len(active):
            return True
        keep = np.ones(len(active), dtype=bool)
        keep[list(ending)] = False
        state, goal, value, active = state.take(keep), goal.take(keep), value[keep], active[keep]
        controllers = [c for c, k in zip(controllers, keep, strict=True) if k]
        noise_rngs = [r for r, k in zip(noise_rngs, keep, strict=True) if k]
        ending.clear()
        return False

    while True:
        history.add(active, state, value, duration)
        for feed in fed:  # the recorders that want this step, of the runs still going
            if step % feed.every == 0:
                feed.add(step, state, *feed.present(active))
        before = history.objective_at(step - stop.stall_steps, active) if step >= stop.stall_steps else None
        if batched:
            for i, status, message in stop.stops(step, value, state.time, before, open_loop):
                ending.setdefault(i, (status, message))
        elif (found := stop.stop(step, value, state.time, before, open_loop)) is not None:
            ending.setdefault(0, found)
        if ending and leave():
            break
        decision = decide(controllers, state, goal)
        if batched and isinstance(decision, Hold) and math.isfinite(float(decision.duration.sum())):
            duration = decision.duration if stop.max_time is None else np.minimum(decision.duration,
                                                                                  stop.max_time - state.time)
            state = state.hold(decision.orientation, duration, decision.world_thrust)
        elif not batched:
            end, state, duration = _own_step(decision if isinstance(decision, Hold) else decision[0], state, value,
                                             step, stop)
            if end is not None:
                ending[0] = end
                leave()
                break
        else:  # each run's own commands (a batch's hold with a duration that is not finite too)
            each: Sequence[Any] = decision if not isinstance(decision, Hold) else [
                Hold(decision.orientation[i], float(decision.duration[i]),
                     None if decision.world_thrust is None else decision.world_thrust[i]) for i in range(len(active))]
            moved, durations = [], []
            for i, commands in enumerate(each):
                end, own, length = _own_step(commands, state.run(i), float(value[i]), step, stop)
                if end is not None:
                    ending[i] = end
                else:
                    moved.append(own)
                    durations.append(length)
            if ending and leave():
                break
            state, duration = SwarmState.stack(moved), np.array(durations)
        for disturb in disturbances:
            state = disturb(state, noise_rngs)
        step += 1
        value = goal.objective(state.positions)
        if on_step is not None:
            on_step(step, float(value.max()) if batched else value)
    ends = np.array([end for _, _, end, _ in outcome])
    return [(status, message, final, arrays)
            for (status, message, _, final), arrays in zip(outcome, history.runs(ends), strict=True)]
