"""Absolute costs of the slower controllers, per step and per run, on shipped specs.

* greedy with ``solver: nelder-mead`` (mode 3, the reference code's search) on
  ``experiments/greedy.yaml``, with the exact solver on the same problem in the same
  loop for scale;
* ``lp_select`` (the reference ClosedloopLP) on ``experiments/feedback.yaml`` and on
  repetition 0 of ``experiments/paper/fig7b.yaml``.

There is no in-process reference implementation; the reference code's own figures
(Octave) are quoted in the note for context only: they come from another machine.
A run's time includes building its controller (for ``lp_select`` the cvxpy problem
and its first compilation), as in a campaign; cvxpy's import is paid before timing.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable

from swarmctl.experiment.build import build
from swarmctl.sim.loop import RunResult, simulate

from .paths import variant
from .table import Row
from .timing import clock, paired, repeated

QUICK_STEPS = 3  # quick runs stop after this many steps: they only show the benchmark works
NELDER_MEAD_REFERENCE = "reference code (Octave): 15-17 ms per Nelder-Mead step, 3 agents"
LP_REFERENCE = "reference code (Octave): about 1.6 s per closed-loop LP run"


def _runner(relative: str, name: str, quick: bool) -> tuple[Callable[[], float], list[RunResult]]:
    """A measurement of one whole run of a variant (built fresh each time, outside the clock),
    and the list its results are appended to."""
    spec = variant(relative, name, [f"controller.max_steps={QUICK_STEPS}"] if quick else None)
    results: list[RunResult] = []

    def measure() -> float:
        p = build(spec)
        return clock(lambda: results.append(simulate(p.state, p.goal, p.controller, p.stop, p.rng, None,
                                                     p.disturbances, p.noise_rng)))

    return measure, results


def _steps(results: list[RunResult]) -> int:
    counts = {r.steps for r in results}
    if len(counts) != 1:
        raise RuntimeError(f"controllers benchmark: expected every repeat of a seeded run to take the same steps, "
                           f"got {sorted(counts)}")
    return counts.pop()


def _describe(result: RunResult) -> str:
    text = f"{result.steps} steps, {result.status}"
    if "lp_solves" in result.metrics:
        text += f", {result.metrics['lp_solves']} LP solves"
    return text


def _capped(quick: bool) -> str:
    return f" (quick: capped at {QUICK_STEPS} steps)" if quick else ""


def nelder_mead(quick: bool, progress: Callable[[str], None]) -> list[Row]:
    repeats = 1 if quick else 3
    progress(f"controllers greedy nelder-mead: {repeats} repeats")
    slow, slow_results = _runner("greedy.yaml", "nelder_mead", quick)
    fast, fast_results = _runner("greedy.yaml", "exact", quick)
    import scipy.optimize  # noqa: F401 - imported by the first Nelder-Mead step otherwise, inside the timing

    fast()  # first calls outside the timing
    fast_results.clear()
    timed = paired(slow, fast, repeats)
    steps, exact_steps = _steps(slow_results), _steps(fast_results)
    ms_step = [v / steps * 1e3 for v in timed.value]
    exact_ms_step = [v / exact_steps * 1e3 for v in timed.reference]
    note = f"greedy.yaml: {_describe(slow_results[0])}; exact: {_describe(fast_results[0])}{_capped(quick)}"
    return [
        Row("controllers", "greedy nelder-mead (mode 3) per step", "ms/step", statistics.median(ms_step),
            statistics.median(exact_ms_step), "greedy exact per step",
            statistics.median(a / b for a, b in zip(ms_step, exact_ms_step, strict=True)), timed.repeats,
            f"{note}; {NELDER_MEAD_REFERENCE}"),
        Row("controllers", "greedy nelder-mead (mode 3) per run", "s/run", timed.median(), timed.reference_median(),
            "greedy exact per run", timed.ratio(), timed.repeats, note),
    ]


LP_SELECT_RUNS = (("feedback.yaml", 2), ("paper/fig7b.yaml", 1))  # (spec, repeats): a run takes 10-60 s


def lp_select(quick: bool, progress: Callable[[str], None]) -> list[Row]:
    import cvxpy  # noqa: F401 - its import (about 2 s) is paid once per process, not per run

    rows = []
    for relative, full_repeats in LP_SELECT_RUNS:
        repeats = 1 if quick else full_repeats
        progress(f"controllers lp_select {relative}: {repeats} repeats")
        measure, results = _runner(relative, "lp_select", quick)
        seconds = repeated(measure, repeats)
        steps = _steps(results)
        note = f"{relative}: {_describe(results[0])}{_capped(quick)}"
        rows += [
            Row("controllers", f"lp_select per step, {relative}", "ms/step",
                statistics.median(seconds) / steps * 1e3, repeats=repeats, note=note),
            Row("controllers", f"lp_select per run, {relative}", "s/run", statistics.median(seconds),
                repeats=repeats, note=f"{note}; {LP_REFERENCE}"),
        ]
    return rows


def run(quick: bool, progress: Callable[[str], None]) -> list[Row]:
    return nelder_mead(quick, progress) + lp_select(quick, progress)
