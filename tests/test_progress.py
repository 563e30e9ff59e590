"""Progress bars are drawn on a terminal only, whatever the time a run takes (issue 12)."""

from __future__ import annotations

import io

from rich.console import Console

from swarmctl.cli import progress


def _late(monkeypatch):
    """Every run looks as if it had taken an hour: a bar would be due."""
    clock = iter(range(0, 10**9, 3600))
    monkeypatch.setattr(progress.time, "perf_counter", lambda: float(next(clock)))


def test_no_bar_on_a_pipe_even_for_a_long_run(monkeypatch):
    _late(monkeypatch)
    sink = io.StringIO()
    console = Console(file=sink)
    assert not console.is_terminal
    step = progress.StepProgress(100, "greedy", enabled=True, console=console)
    sweep = progress.SweepProgress("greedy", enabled=True, workers=2, console=console)
    sweep.start(10, 0)
    for k in range(1, 5):
        step(k, 1.0 / k)
        sweep.finished("converged")
    step.close()
    sweep.close()
    assert sink.getvalue() == "" and step.bar is None and sweep.bar is None


def test_a_bar_on_a_terminal_after_its_first_second(monkeypatch):
    _late(monkeypatch)
    console = Console(file=io.StringIO(), force_terminal=True)
    step = progress.StepProgress(100, "greedy", enabled=True, console=console)
    step(1, 0.5)
    assert step.bar is not None
    step.close()
    assert step.bar is None
