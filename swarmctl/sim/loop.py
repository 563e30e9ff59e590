"""The closed loop: controller -> commands -> exact model -> one recorded row per step.

No I/O happens here; :class:`RunResult` holds arrays, and ``swarmctl.io`` turns
them into Parquet tables and Rerun recordings at the edge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping, Sequence

import numpy as np

from swarmctl.control.base import Controller
from swarmctl.core.commands import Command, Hold, Revolve, Translate, apply
from swarmctl.core.goals import Goal
from swarmctl.core.numerics import NumericalError
from swarmctl.core.rotations import as_quaternion
from swarmctl.core.swarm import SwarmState

from .frames import FrameRecorder, Frames
from .stop import NUMERICAL_ERROR, StopRule, duration_fault, numerical_message, state_fault

#: A disturbance acts on the state after every control step: ``(state, rng) -> state``.
Disturbance = Callable[[SwarmState, np.random.Generator], SwarmState]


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
            clipped.append(Translate(duration) if isinstance(command, Translate) else Hold(command.orientation, duration, command.world_thrust))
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
    """Run ``controller`` from ``state`` until ``stop`` says so.

    ``rng`` is handed to the controller at reset; ``disturbances`` (see
    ``swarmctl.core.disturbances``) act after every step with ``noise_rng``, a separate stream,
    so a run is a pure function of its inputs and the generators' seeds.
    ``on_step(step, objective)``, when given, is called after every step (progress
    display); it must not change anything. ``recorders`` receive the per-agent states
    (default: one :class:`FrameRecorder` of every step and agent); the result's
    ``frames`` are those of the first, and a run with ``recorders=()`` keeps none (only
    its final state).
    """
    if (state.n_agents, state.dim) != (goal.n_agents, goal.dim):
        raise ValueError(
            f"Expected a goal for {state.n_agents} agents in {state.dim}D, "
            f"got one for {goal.n_agents} agents in {goal.dim}D"
        )
    if disturbances and noise_rng is None:
        raise ValueError("Expected a noise_rng for the disturbances, got None")
    if not isinstance(controller, Controller):
        raise TypeError(f"Expected a swarmctl.control.Controller, got {type(controller).__name__}")
    recorders = (FrameRecorder(),) if recorders is None else tuple(recorders)
    with _single_threaded_blas():
        status, message, state, series = _run(state, goal, controller, stop, rng, on_step, disturbances,
                                              noise_rng, recorders)
    step = len(series[0]) - 1
    for recorder in recorders:
        recorder.add(step, state)  # the final state, whatever the stride
    times, objectives, durations, orientations = series
    result = RunResult(
        status=status,
        message=message,
        time=np.array(times),
        objective=np.array(objectives),
        duration=np.array(durations),
        orientation=np.stack(orientations),
        frames=recorders[0].frames() if recorders else Frames.empty(state.dim),
        final=state,
        markers=goal.markers,
    )
    return with_report(result, controller.report(result))


def _run(state, goal, controller, stop, rng, on_step, disturbances, noise_rng, recorders):
    """The loop itself: ``(status, message, final state, (times, objectives, durations, orientations))``."""
    open_loop = controller.open_loop
    try:
        controller.reset(state, goal, rng)
        fault = None
    except NumericalError as exc:  # a plan computed from overflowing inputs
        fault = str(exc)
    times, objectives, durations, orientations = [state.time], [goal.objective(state.positions)], [0.0], \
        [state.orientation]
    for recorder in recorders:
        recorder.add(0, state)
    if fault is not None:
        return NUMERICAL_ERROR, numerical_message(0, fault), state, (times, objectives, durations, orientations)
    status, message = "max_steps", ""
    while True:
        step = len(objectives) - 1
        value = objectives[-1]
        if not math.isfinite(value + state.time):  # one test for both; finite almost always
            fault = state_fault(value, state.time)
            if fault is not None:
                status, message = NUMERICAL_ERROR, numerical_message(step, fault)
                break
        if value <= stop.tol and not open_loop:
            status, message = "converged", stop.converged_message(value, step)
            break
        if step >= stop.stall_steps and not open_loop:
            before = objectives[-1 - stop.stall_steps]
            if before - value <= stop.stall_rtol * before:
                status, message = "stalled", stop.stalled_message(value)
                break
        if step >= stop.max_steps:
            status, message = "max_steps", stop.max_steps_message(value)
            break
        if stop.max_time is not None and state.time >= stop.max_time:
            status, message = "max_time", stop.max_time_message(value)
            break
        try:
            commands = controller(state, goal)
        except NumericalError as exc:  # a matrix it decomposes is not finite (never handed to LAPACK)
            status, message = NUMERICAL_ERROR, numerical_message(step, str(exc))
            break
        if not commands:
            status, message = stop.plan_complete(value, step)
            break
        if stop.max_time is not None:
            commands = _clip_to(commands, stop.max_time - state.time)
        duration = _duration(commands)
        if not math.isfinite(duration):
            status, message = NUMERICAL_ERROR, numerical_message(step, duration_fault(duration))
            break
        state = apply(state, commands)
        for disturb in disturbances:
            state = disturb(state, noise_rng)
        step += 1
        durations.append(duration)
        times.append(state.time)
        orientations.append(state.orientation)
        objectives.append(goal.objective(state.positions))
        for recorder in recorders:
            if recorder.wants(step):
                recorder.add(step, state)
        if on_step is not None:
            on_step(step, objectives[-1])
    return status, message, state, (times, objectives, durations, orientations)
