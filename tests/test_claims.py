"""The pass rules of `swarmctl reproduce`'s claims on the sets a reviewer would try first:
nothing measured, all zero, one problem of three failing (the table of pass rules in docs/validation.md). Every case
must fail, and say why in its words."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from helpers import EXPERIMENTS, run_spec

from swarmctl.paper import claims as C
from swarmctl.paper.results import Results


class Curves:
    """A results stand-in with just ``curve(key)``: V after each step of each run."""

    def __init__(self, curves: dict[str, list[float]]):
        self.curves = {k: np.asarray(v, dtype=float) for k, v in curves.items()}

    def curve(self, key):
        return np.arange(len(self.curves[key])), self.curves[key]


def test_monotone_fails_on_no_runs_and_on_runs_without_a_step():
    assert not C._monotone_measurement(Curves({}), []).passed
    m = C._monotone_measurement(Curves({"a": [3.0], "b": [2.0]}), ["a", "b"])
    assert not m.passed and m.value is None and "none of the 2 runs took a step" in m.measured
    assert C._monotone_measurement(Curves({"a": [3.0, 2.0], "b": [2.0, 1.0]}), ["a", "b"]).passed
    assert not C._monotone_measurement(Curves({"a": [3.0, 2.0], "b": [2.0, 2.5]}), ["a", "b"]).passed


def fractions(*values):
    return pd.DataFrame({"n_agents": [10 ** (k + 1) for k in range(len(values))], "fraction": values})


@pytest.mark.parametrize(("row", "passes"), [
    ((0.0, 0.0, 0.0), False),  # never rises, but shows nothing
    ((1.0, 1.0, 1.0), False),  # never rises, never falls
    ((1.0, 0.5, 0.7), False),  # rises
    ((1.0,), False),  # one size: nothing to compare
    ((), False),
    ((1.0, 0.6, 0.1), True),
    ((1.0, 0.0, 0.0), True),  # falls; the words say the zeros decide nothing
])
def test_scaling_large_needs_a_fall_not_a_row_of_zeros(row, passes):
    m = C._falls_measurement(fractions(*row), "fractions")
    assert m.passed is passes, m.measured
    if row == (0.0, 0.0, 0.0):
        assert "no run converges at any n" in m.measured
    if row == (1.0, 0.0, 0.0):
        assert "none converges from n = 100 on, so only n <= 100 decide it (2 of 3 sizes)" in m.measured


def times(random, lp, greedy):
    """Fig. 7b's runs table: total times per method, None for a run that did not converge."""
    rows = []
    for variant, values in (("random", random), ("lp_select", lp), ("greedy", greedy)):
        rows += [{"variant": variant, "repetition": k, "status": "converged" if t is not None else "max_steps",
                  "total_time": t if t is not None else 1e3} for k, t in enumerate(values)]
    columns = ["variant", "repetition", "status", "total_time"]
    return type("Runs", (), {"runs": pd.DataFrame(rows, columns=columns)})()


def test_fig7b_compares_only_on_most_problems():
    # Ratios in range (random 2x, LP-selected 1x), but random converges on 2 of 4 problems.
    half = C.check_fig7b(times([20.0, 40.0, None, None], [10.0, 20.0, 30.0, 40.0], [10.0, 20.0, 30.0, 40.0]))
    for m in half.values():
        assert not m.passed and "over the 2 of 4 problems" in m.measured
        assert "75% of the problems, not met" in m.measured
    full = C.check_fig7b(times([20.0, 40.0, 60.0, None], [10.0, 20.0, 30.0, 40.0], [10.0, 20.0, 30.0, 40.0]))
    assert all(m.passed for m in full.values()), full  # 3 of 4 meets the threshold
    assert not any(m.passed for m in C.check_fig7b(times([], [], [])).values())


def test_fig6ab_reach_counts_every_problem(tmp_path):
    """Three of Fig. 6a's problems with a budget of 2,000 steps: repetition 2 needs about 28,600
    (docs/greedy.md#how-fast), so the claim fails on it, names it and gives its prediction."""
    out = run_spec(EXPERIMENTS / "paper" / "fig6ab.yaml", tmp_path / "r", "variants={exact: {}}", "-r", "3",
                   "controller.max_steps=2000", "record.rerun=none")
    r = Results.load(out)
    m = C._reach_measurement(r, r.select("exact"), 1e-6)
    assert not m.passed, m.measured
    assert m.measured.startswith("2/3 problems reach V <= tol 1e-06 within 2000 steps")
    assert "repetition 2 max_steps" in m.measured and "predicted 2.86e+04" in m.measured
    assert m.value is not None and m.value > 1e-3  # the worst final V, repetition 2's
    empty = C._reach_measurement(r, r.select("exact").iloc[:0], 1e-6)
    assert not empty.passed and empty.measured.startswith("0/0")


def test_fig6cd_eq26_counts_every_problem(tmp_path):
    """Repetition 1 of Fig. 6c needs 9,276 steps: with 1,000 it stops and the claim fails, although
    the shown run (repetition 0) and the other converged run end at eq. (26)'s point."""
    out = run_spec(EXPERIMENTS / "paper" / "fig6cd.yaml", tmp_path / "r", "-r", "3", "controller.max_steps=1000",
                   "record.rerun=none")
    m = C.check_fig6cd(Results.load(out))["fig6cd.eq26"]
    assert not m.passed and m.measured.startswith("2/3 problems converged"), m.measured
    assert m.value is not None and m.value <= 1e-3
