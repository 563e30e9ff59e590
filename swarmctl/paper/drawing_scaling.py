"""Beyond the paper: greedy with thrust perturbations against the number of agents (``experiments/scaling.yaml``).

Three panels against n (log axes): the fraction of runs that converged within the step
budget, the actuation time of those that did (median and the 10-90 % range), and the wall
time per control step with its fitted log-log slope.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from swarmctl.paper.drawing import T_LABEL, Drawn, legend_above, panel, save
from swarmctl.paper.results import Results
from swarmctl.paper.style import BLUE, GREY, PAGE, VERMILLION, styled

#: Below this many agents the per-step cost is Python's overhead, not the agents: the
#: slope is fitted above it.
FIT_FROM = 1_000


def by_agents(results: Results) -> pd.DataFrame:
    """One row per n: runs, converged fraction, time-to-converge quantiles, wall ms per step."""
    runs = results.select()
    converged = runs["status"] == "converged"
    runs = runs.assign(converged=converged, t=runs["total_time"].where(converged),  # t: NaN unless converged
                       v_ratio=runs["final_objective"] / runs["initial_objective"],
                       ms_per_step=1e3 * runs["wall_seconds"] / runs["steps"].clip(lower=1))
    return runs.groupby("n_agents").agg(
        runs=("run_key", "size"), converged=("converged", "sum"), fraction=("converged", "mean"),
        t_median=("t", "median"), t_low=("t", lambda t: t.quantile(0.1)), t_high=("t", lambda t: t.quantile(0.9)),
        v_ratio=("v_ratio", "median"), ms_per_step=("ms_per_step", "median"), max_steps=("steps", "max"),
    ).reset_index()


def marginal_cost(table: pd.DataFrame) -> np.ndarray:
    """Wall ms per step above that of the smallest swarm: what the agents cost, without the
    fixed per-step overhead of Python and the 3x3 SVD."""
    return table["ms_per_step"].to_numpy() - float(table["ms_per_step"].iloc[0])


def step_fit(table: pd.DataFrame) -> tuple[float, float, np.ndarray]:
    """Least-squares log-log line of :func:`marginal_cost` against n for n >= FIT_FROM: its slope,
    its intercept (log10 ms) and the n it fits; nan slope and intercept if < 2 points."""
    n, cost = table["n_agents"].to_numpy(), marginal_cost(table)
    keep = (n >= FIT_FROM) & (cost > 0)
    if keep.sum() < 2:
        return float("nan"), float("nan"), n[keep]
    slope, intercept = np.polyfit(np.log10(n[keep]), np.log10(cost[keep]), 1)
    return float(slope), float(intercept), n[keep]


@styled
def draw_scaling(results: Results, stem: Path) -> Drawn:
    table = by_agents(results)
    n = table["n_agents"].to_numpy()
    sigma = results.task(results.select().iloc[0].run_key).spec.noise.thrust_sigma
    fig = Figure(figsize=(PAGE, 2.9), layout="constrained")
    a, b, c = fig.subplots(1, 3, sharex=True)

    a.semilogx(n, table["fraction"], "o-", color=BLUE, ms=3.5)
    a.set_ylim(-0.05, 1.05)
    a.set_xlabel("agents n")
    a.set_ylabel(f"fraction converged in {table['max_steps'].max()} steps")
    panel(a, "a")

    done = table.dropna(subset=["t_median"])
    handles = []
    if len(done):
        handles.append(b.errorbar(done["n_agents"], done["t_median"],
                                  yerr=[done["t_median"] - done["t_low"], done["t_high"] - done["t_median"]],
                                  fmt="o-", color=BLUE, ms=3.5, capsize=2, label="converged: median, 10-90 %"))
        b.set_ylim(0, 1.3 * float(done["t_high"].max()))
    b.set_xscale("log")
    b.set_xlabel("agents n")
    b.set_ylabel(T_LABEL)
    panel(b, "b")
    # Runs that did not converge still say how far they got: the objective's median fall.
    ratio = b.twinx()
    handles += ratio.loglog(n, table["v_ratio"], "s--", mfc="none", color=GREY, ms=3.5,
                            label="all runs: median final V / V0")
    ratio.set_ylabel("final V / initial V")
    ratio.set_ylim(top=2.0)
    legend_above(b, handles=handles)

    c.loglog(n, table["ms_per_step"], "o", color="black", ms=3.5, label="median over runs")
    extra = marginal_cost(table)
    c.loglog(n[extra > 0], extra[extra > 0], "s", mfc="none", color=VERMILLION, ms=3.5,
             label=f"minus the cost at n = {n[0]:,}")
    slope, intercept, fitted = step_fit(table)
    if np.isfinite(slope):
        xs = np.array([fitted.min(), fitted.max()])
        c.loglog(xs, 10 ** (intercept + slope * np.log10(xs)), "--", color=VERMILLION, lw=1.0,
                 label=f"fit for n >= {FIT_FROM:,}: slope {slope:.2f}")
    c.set_xlabel("agents n")
    c.set_ylabel("wall time per step (ms)")
    panel(c, "c")
    legend_above(c)
    caption = (
        f"Beyond the paper: greedy feedback with thrust perturbations (eq. 36, sigma = {sigma:g}) bringing n "
        "agents to the origin, against n. (a) The fraction of runs that reach V <= 0.05 n within the step "
        "budget. (b) The actuation time of the runs that converge (median and 10-90 % range) and, for all runs, "
        "the median of final V / initial V (right axis). (c) The wall time of a control step (median over runs), "
        f"the same less the cost at the smallest n, and its log-log fit for n >= {FIT_FROM:,}.")
    return save(fig, stem, caption)
