"""Repetitions of one run advanced together: the closed loop of :mod:`swarmctl.sim.loop` on a
batch of swarms ``(runs, n, d)`` (``docs/batching.md``).

The runs of a batch share everything but their initial state, their goal targets ``d`` and
their generators: one spec and variant at one grid point, different repetitions. Each step
is a handful of stacked array operations for all the runs still going (one stacked SVD for
the greedy rotations), while every run draws its random numbers from its own generators,
in the order and shapes ``simulate`` draws them. So each run's result is the one
``simulate`` returns for it: the same status, message and step count, the same arrays to
the bit (every stacked operation rounds each run as the one-run operation does; see
``GoalBatch`` and ``best_rotations``). A run that has stopped no longer changes and draws
nothing more. No I/O happens here.
"""

from __future__ import annotations

import math
from typing import Callable, Protocol, Sequence

import numpy as np

from swarmctl.control.base import Controller
from swarmctl.control.feedback import Greedy, batch_choice, hold_batch
from swarmctl.core.disturbances import PositionNoise, ThrustPerturbation
from swarmctl.core.goals import Goal, GoalBatch, same_map
from swarmctl.core.numerics import NumericalError
from swarmctl.core.swarm import SwarmState
from swarmctl.sim.frames import Frames
from swarmctl.sim.loop import Disturbance, RunResult, with_report
from swarmctl.sim.stop import NUMERICAL_ERROR, StopRule, duration_fault, numerical_message, state_fault

#: The disturbances with a batched form (``batch(positions, thrust, rngs)``).
BATCH_DISTURBANCES = (ThrustPerturbation, PositionNoise)


class BatchRun(Protocol):
    """What one run of a batch brings: the arguments of ``simulate`` (``RunInputs`` fits)."""

    state: SwarmState
    goal: Goal
    controller: Controller
    stop: StopRule
    rng: np.random.Generator
    disturbances: Sequence[Disturbance]
    noise_rng: np.random.Generator | None


def supports_batch(controller: Controller, disturbances: Sequence[Disturbance] = ()) -> bool:
    """True when runs of ``controller`` with ``disturbances`` can go through :func:`simulate_batch`:
    the exact greedy or random rotations, thrust perturbations and position noise. Every goal can."""
    return batch_choice(controller) is not None and all(type(d) in BATCH_DISTURBANCES for d in disturbances)


def draws_randomness(controller: Controller, disturbances: Sequence[Disturbance] = ()) -> bool:
    """Whether a run of these consumes random numbers; True unless known not to (the exact
    greedy draws nothing, a disturbance with sigma = 0 draws nothing)."""
    quiet_controller = type(controller) is Greedy and controller.config.solver == "exact"
    quiet_noise = all(type(d) in BATCH_DISTURBANCES and d.sigma == 0 for d in disturbances)
    return not (quiet_controller and quiet_noise)


def _same_inputs(a: BatchRun, b: BatchRun) -> bool:
    arrays = ((a.state.positions, b.state.positions), (a.state.thrust, b.state.thrust),
              (a.state.orientation, b.state.orientation), (a.goal.d, b.goal.d), (a.goal.markers, b.goal.markers))
    return (all(np.array_equal(x, y) for x, y in arrays) and a.state.time == b.state.time
            and a.goal.kind == b.goal.kind and same_map(a.goal.map, b.goal.map)
            and type(a.controller) is type(b.controller) and a.controller.settings() == b.controller.settings()
            and a.stop == b.stop and tuple(a.disturbances) == tuple(b.disturbances))


def identical_inputs(problems: Sequence[BatchRun]) -> bool:
    """True when every run of ``problems`` must give the same result: equal initial states,
    goals, controller settings, stop rules and disturbances, and nothing that draws random
    numbers (a noiseless exact greedy from ``problem_seed``'s initial conditions). O(runs n)."""
    if not problems:
        return True
    first = problems[0]
    return all(not draws_randomness(p.controller, p.disturbances) and _same_inputs(first, p) for p in problems)


def _check(problems: Sequence[BatchRun]) -> None:
    """Raise what ``simulate`` raises for a bad run, or why these runs are not one batch."""
    first = problems[0]
    for i, p in enumerate(problems):
        if (p.state.n_agents, p.state.dim) != (p.goal.n_agents, p.goal.dim):
            raise ValueError(f"Expected a goal for {p.state.n_agents} agents in {p.state.dim}D, "
                             f"got one for {p.goal.n_agents} agents in {p.goal.dim}D (run {i})")
        if p.disturbances and p.noise_rng is None:
            raise ValueError(f"Expected a noise_rng for the disturbances, got None (run {i})")
        if not isinstance(p.controller, Controller):
            raise TypeError(f"Expected a swarmctl.control.Controller, got {type(p.controller).__name__} (run {i})")
        if not supports_batch(p.controller, p.disturbances):
            raise ValueError(f"Expected a controller and disturbances with a batched step (supports_batch), got "
                             f"{type(p.controller).__name__} {p.controller.settings()} with "
                             f"{[type(d).__name__ for d in p.disturbances]} (run {i})")
        differs = [name for name, same in (
            ("swarm shape", p.state.positions.shape == first.state.positions.shape),
            ("controller", type(p.controller) is type(first.controller)
             and p.controller.settings() == first.controller.settings()),
            ("stop rule", p.stop == first.stop),
            ("disturbances", tuple(p.disturbances) == tuple(first.disturbances))) if not same]
        if differs:
            raise ValueError(f"Expected runs of one spec in a batch, got run {i} with another {differs[0]} than run 0")


def _run_result(controller: Controller, *, status: str, message: str, time: np.ndarray, objective: np.ndarray,
                duration: np.ndarray, orientation: np.ndarray, positions: np.ndarray, thrust: np.ndarray,
                world_thrust: np.ndarray, markers: np.ndarray) -> RunResult:
    """One run's ``RunResult`` (every step and agent in its frames) with its controller's report,
    as ``simulate`` ends."""
    final = SwarmState(positions[-1], thrust[-1], orientation[-1], float(time[-1]))
    frames = Frames(np.arange(len(time), dtype=np.int64), None, positions, world_thrust)
    result = RunResult(status=status, message=message, time=time, objective=objective, duration=duration,
                       orientation=orientation, frames=frames, final=final, markers=markers)
    return with_report(result, controller.report(result))


def _stops(stop: StopRule, step: int, value: np.ndarray, time: np.ndarray,
           before: np.ndarray | None) -> list[tuple[int, str, str]]:
    """``(index, status, message)`` of the runs that stop before this step, by ``simulate``'s
    rules in its order (``numerical_error`` first); ``before`` is each run's objective
    ``stall_steps`` steps ago."""
    ended = np.zeros(len(value), dtype=bool)
    found: list[tuple[int, str, str]] = []
    if not math.isfinite(float(value.sum() + time.sum())):  # one test for all; finite almost always
        for i in np.flatnonzero(~np.isfinite(value + time)):
            fault = state_fault(float(value[i]), float(time[i]))
            if fault is not None:
                found.append((int(i), NUMERICAL_ERROR, numerical_message(step, fault)))
                ended[i] = True

    def take(mask: np.ndarray, status: str, say: Callable[[float], str]) -> None:
        if not np.count_nonzero(mask):
            return
        for i in np.flatnonzero(mask & ~ended):
            found.append((int(i), status, say(float(value[i]))))
        ended[mask] = True

    take(value <= stop.tol, "converged", lambda v: stop.converged_message(v, step))
    if before is not None:
        take(before - value <= stop.stall_rtol * before, "stalled",
             stop.stalled_message)
    if step >= stop.max_steps:
        take(np.ones(len(value), dtype=bool), "max_steps",
             stop.max_steps_message)
    if stop.max_time is not None:
        take(time >= stop.max_time, "max_time", stop.max_time_message)
    return found


class _History:
    """The rows of every step, kept for the runs still going at that step (``active``, ascending)."""

    def __init__(self):
        self.active: list[np.ndarray] = []
        self.columns: dict[str, list[np.ndarray]] = {k: [] for k in ("positions", "thrust", "orientation", "time",
                                                                     "objective", "duration")}

    def add(self, active: np.ndarray, **rows: np.ndarray) -> None:
        self.active.append(active)
        for key, value in rows.items():
            self.columns[key].append(value)

    def objective_at(self, step: int, active: np.ndarray) -> np.ndarray:
        """The objective at ``step`` of the runs ``active`` (all of them were going then)."""
        return self.columns["objective"][step][np.searchsorted(self.active[step], active)]

    def runs(self, ends: np.ndarray) -> list[dict[str, np.ndarray]]:
        """Each run's arrays, rows 0 to ``ends[b]``."""
        sizes = np.array([len(a) for a in self.active])
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        stacked = {key: np.concatenate(values) for key, values in self.columns.items()}
        self.columns.clear()
        out = []
        for b, end in enumerate(ends):
            steps = np.arange(end + 1)
            # Runs leave the ascending active set for good, so run b's row at step k is behind
            # those of the runs c < b that were still going, i.e. whose last step is >= k.
            gone = np.searchsorted(np.sort(ends[:b]), steps, side="left")
            rows = offsets[steps] + b - gone
            out.append({key: values[rows] for key, values in stacked.items()})
        return out


def _advance(problems: Sequence[BatchRun],
             on_step: Callable[[int, float], None] | None) -> list[tuple[str, str, dict[str, np.ndarray]]]:
    """Run the batch; each run's status, message and arrays."""
    first = problems[0]
    stop, disturbances = first.stop, tuple(first.disturbances)
    every_goal = GoalBatch.of([p.goal for p in problems])
    goals = every_goal
    for p in problems:
        p.controller.reset(p.state, p.goal, p.rng)
    choose = batch_choice(first.controller)
    count = len(problems)
    active = np.arange(count)
    X = np.stack([p.state.positions for p in problems])
    V = np.stack([p.state.thrust for p in problems])
    R = np.stack([p.state.orientation for p in problems])
    t = np.array([p.state.time for p in problems], dtype=float)
    value = goals.objective(X)
    history = _History()
    history.add(active, positions=X, thrust=V, orientation=R, time=t, objective=value, duration=np.zeros(count))
    ends = np.zeros(count, dtype=int)
    outcome: list[tuple[str, str]] = [("", "")] * count
    rngs = [p.rng for p in problems]
    noise_rngs = [p.noise_rng for p in problems]
    step = 0

    def end(stopped: list[tuple[int, str, str]]) -> np.ndarray:
        """Record why the runs ``stopped`` (indices into ``active``) ended at this step; the
        mask of the others."""
        keep = np.ones(len(active), dtype=bool)
        for i, status, message in stopped:
            outcome[active[i]] = (status, message)
            ends[active[i]] = step
            keep[i] = False
        return keep

    def going(keep: np.ndarray):
        """The goals and generators of the runs ``active[keep]``."""
        still = active[keep]
        return every_goal.take(still), [problems[b].rng for b in still], [problems[b].noise_rng for b in still]

    while True:
        before = history.objective_at(step - stop.stall_steps, active) if step >= stop.stall_steps else None
        stopped = _stops(stop, step, value, t, before)
        if stopped:
            keep = end(stopped)
            goals, rngs, noise_rngs = going(keep)
            active, X, V, R, t = active[keep], X[keep], V[keep], R[keep], t[keep]
            if not len(active):
                break
        try:
            target = choose(goals, X, V, R, rngs)  # each run turns to its target orientation (Hold)
        except NumericalError as exc:
            if exc.runs is None:
                raise
            # simulate's controller raises for each of them; a choice that raises has drawn
            # nothing (the exact greedy), so the others choose again.
            keep = end([(i, NUMERICAL_ERROR, numerical_message(step, m)) for i, m in sorted(exc.runs.items())])
            goals, rngs, noise_rngs = going(keep)
            active, X, V, R, t = active[keep], X[keep], V[keep], R[keep], t[keep]
            if not len(active):
                break
            target = choose(goals, X, V, R, rngs)
        R = target
        W, tau = hold_batch(goals, X, V, R)
        if stop.max_time is not None:
            tau = np.minimum(tau, stop.max_time - t)
        if not math.isfinite(float(tau.sum())):  # simulate's check of the step's duration
            keep = end([(int(i), NUMERICAL_ERROR, numerical_message(step, duration_fault(float(tau[i]))))
                        for i in np.flatnonzero(~np.isfinite(tau))])
            goals, rngs, noise_rngs = going(keep)
            active, X, V, R, t, W, tau = active[keep], X[keep], V[keep], R[keep], t[keep], W[keep], tau[keep]
            if not len(active):
                break
        X = X + tau[:, None, None] * W
        t = t + tau
        for disturbance in disturbances:
            X, V = disturbance.batch(X, V, noise_rngs)
        value = goals.objective(X)
        step += 1
        history.add(active, positions=X, thrust=V, orientation=R, time=t, objective=value, duration=tau)
        if on_step is not None:
            on_step(step, float(value.max()))
    return [(status, message, arrays) for (status, message), arrays in zip(outcome, history.runs(ends))]


def simulate_batch(problems: Sequence[BatchRun], on_step: Callable[[int, float], None] | None = None,
                   share_identical: bool = True) -> list[RunResult]:
    """``simulate`` for each run of ``problems``, all advanced together; one ``RunResult`` each.

    The runs must share n, dim, the goal's kind and map, the controller's kind and settings,
    the stop rule and the disturbances (``supports_batch`` must hold); they differ in their
    initial states, goal targets and generators. With ``share_identical`` a batch of
    :func:`identical_inputs` is run once and its arrays copied to every run.
    ``on_step(step, objective)`` is called after every step with the largest objective of
    the runs still going; it must not change anything.
    """
    if not problems:
        return []
    _check(problems)
    shared = share_identical and len(problems) > 1 and identical_inputs(problems)
    if shared:
        for p in problems[1:]:  # as simulate would: each controller checks its run
            p.controller.reset(p.state, p.goal, p.rng)
        ran = _advance(problems[:1], on_step) * len(problems)
    else:
        ran = _advance(problems, on_step)
    results = []
    for p, (status, message, arrays) in zip(problems, ran):
        if shared:  # every run owns its arrays
            arrays = {key: value.copy() for key, value in arrays.items()}
        results.append(_run_result(
            p.controller, status=status, message=message, time=arrays["time"], objective=arrays["objective"],
            duration=arrays["duration"], orientation=arrays["orientation"], positions=arrays["positions"],
            thrust=arrays["thrust"], world_thrust=arrays["thrust"] @ np.ascontiguousarray(arrays["orientation"].transpose(0, 2, 1)), markers=p.goal.markers))
    return results
