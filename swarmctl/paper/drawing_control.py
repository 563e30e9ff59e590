"""Figs. 5-7: controllers that bring agents to goals (paper sections III-D to IV).

Fig. 5: open-loop LP plans (eq. 27); Fig. 6: greedy feedback (eq. 31, 33) to goals and to
a meeting (eq. 26); Fig. 7: LP path length against N, the feedback methods compared, and
Monte Carlo runs with noise and perturbations (eq. 36).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from swarmctl.paper.drawing import (
    BAND,
    LEN,
    METHOD_STYLE,
    T_LABEL,
    V_LABEL,
    Drawn,
    agent_color,
    agent_handles,
    auto_view,
    equal_3d,
    figure_legend,
    goals_3d,
    label_3d,
    legend_above,
    marker_handles,
    median_band,
    panel,
    paths_3d,
    plain_log_ticks,
    save,
)
from swarmctl.paper.results import Results, converged_times, lp_complete, lp_table, meeting_point, resample
from swarmctl.paper.style import PAGE, VERMILLION, styled


@styled
def draw_fig5(results: Results, stem: Path) -> Drawn:
    """Open-loop LP plans for two and three agents; distances to goals against time."""
    variants = sorted(results.runs["variant"].unique(), key=lambda v: int(results.run(v).n_agents))
    fig = Figure(figsize=(PAGE, 5.6), layout="constrained")
    most = 0
    words = []
    for col, variant in enumerate(variants):
        run = results.run(variant)
        key = run.run_key
        pos, goals = results.positions(key), results.goal_points(key)
        most = max(most, pos.shape[1])
        ax = fig.add_subplot(2, len(variants), col + 1, projection="3d")
        paths_3d(ax, pos)
        cloud = np.vstack([pos.reshape(-1, 3), goals])
        scale = 0.08 * np.ptp(cloud, axis=0).max()
        for k in range(len(pos) - 1):  # the frame's z-axis during the coming segment (shared by all agents)
            z = results.orientation(key, k + 1)[:, 2]
            for i in range(pos.shape[1]):
                ax.quiver(*pos[k, i], *(scale * z), color="black", lw=0.6, arrow_length_ratio=0.35)
        ax.scatter(*pos[1:-1].reshape(-1, 3).T, s=3, color="0.2", depthshade=False)
        goals_3d(ax, goals)
        equal_3d(ax, cloud)
        label_3d(ax)
        auto_view(ax, cloud)
        panel(ax, "ab"[col])
        bottom = fig.add_subplot(2, len(variants), len(variants) + col + 1)
        t, _ = results.curve(key)
        # Within a segment every agent moves in a straight line at constant speed, so positions
        # interpolate linearly in t between the recorded steps (exactly); distances do not.
        fine = np.unique(np.concatenate([np.linspace(t[k], t[k + 1], 25) for k in range(len(t) - 1)] + [t]))
        for i in range(pos.shape[1]):
            path = np.stack([np.interp(fine, t, pos[:, i, j]) for j in range(3)], axis=1)
            bottom.plot(fine, np.linalg.norm(path - goals[i], axis=1), color=agent_color(i), lw=1.2)
            bottom.plot(t, np.linalg.norm(pos[:, i] - goals[i], axis=1), "o", ms=2.5, color=agent_color(i))
        bottom.set_xlabel(T_LABEL)
        bottom.set_ylabel(f"distance to goal {LEN}")
        bottom.set_ylim(bottom=-0.02 * bottom.get_ylim()[1])
        bottom.grid(alpha=0.3)
        panel(bottom, "cd"[col])
        words.append(f"({'ab'[col]}) {run.n_agents} agents, a plan of N_k = {int(run.segments)} segments "
                     f"and duration T = {run.plan_duration:.4g}")
    figure_legend(fig, agent_handles(most) + marker_handles() + [
        Line2D([], [], ls="", marker="o", color="0.2", markersize=2.5, label="segment ends"),
        Line2D([], [], color="black", lw=0.8, label="local frame's z-axis for the next segment")], ncol=4)
    caption = (
        "Fig. 5: open-loop control by linear programming (eq. 27) from N = 200 candidate rotations: "
        + "; ".join(words) + ". Coloured lines are the agents' paths, green rings their goals; the black "
        "arrows are the local coordinate frame's z-axis (the third column of the shared orientation R) for the "
        "subsequent segment, drawn at every agent. (c, d) Each agent's distance to its goal against actuation "
        "time (dots: segment ends): all agents reach their goals at the same time, after the same total distance.")
    return save(fig, stem, caption)


def _objective_axes(ax, tol: float, tol_label: str = "tol") -> None:
    ax.axhline(tol, color="0.5", lw=0.8, ls=":", label=tol_label)
    ax.set_xlabel(T_LABEL)
    ax.set_ylabel(V_LABEL)
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    legend_above(ax, ncol=2)


def _objective_panel(ax, results: Results, curves: list[tuple[str, dict]]) -> None:
    """The objective against time of the runs ``(run key, style)``, with the first one's tol."""
    for key, style in curves:
        t, v = results.curve(key)
        ax.semilogy(t, v, color=style["color"], ls=style["ls"], lw=1.4, label=style["label"])
    _objective_axes(ax, float(results.task(curves[0][0]).spec.controller.tol))


@styled
def draw_fig6ab(results: Results, stem: Path) -> Drawn:
    """(a) three agents to goals by exact greedy feedback; (b) the objective, exact and Nelder-Mead."""
    run = results.run("exact")
    key = run.run_key
    pos, goals = results.positions(key), results.goal_points(key)
    fig = Figure(figsize=(PAGE, 3.0), layout="constrained")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    paths_3d(ax, pos)
    goals_3d(ax, goals)
    equal_3d(ax, np.vstack([pos.reshape(-1, 3), goals]))
    label_3d(ax)
    auto_view(ax, pos.reshape(-1, 3))
    if np.ptp(ax.get_xlim()) < 0.5 * np.ptp(ax.get_ylim()):  # x seen nearly end-on: one tick, or they collide
        ax.set_xticks([float(np.round(np.mean(ax.get_xlim())))])
    panel(ax, "a")
    right = fig.add_subplot(1, 2, 2)
    _objective_panel(right, results, [(results.run(v).run_key, METHOD_STYLE[v]) for v in ("exact", "nelder_mead")
                                      if v in set(results.runs["variant"])])
    panel(right, "b")
    figure_legend(fig, agent_handles(pos.shape[1]) + marker_handles(), ncol=5)
    caption = (
        f"Fig. 6a-b: greedy feedback (eq. 33 with the step of eq. 31). (a) Three agents reach arbitrary goal "
        f"locations (green rings) simultaneously, in {int(run.steps)} steps; coloured lines are their paths. "
        "(b) The objective against actuation time decreases monotonically: the exact greedy rotation (Wahba's "
        "problem) and the reference Nelder-Mead search.")
    return save(fig, stem, caption)


@styled
def draw_fig6cd(results: Results, stem: Path) -> Drawn:
    """(c) four agents meet at their running mean, at eq. (26)'s point; (d) the objective."""
    run = results.run()
    key = run.run_key
    pos = results.positions(key)
    meet = meeting_point(results, key)
    fig = Figure(figsize=(PAGE, 3.0), layout="constrained")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    paths_3d(ax, pos)
    ax.scatter(*meet, s=110, marker="*", color="white", edgecolor="black", linewidth=0.7, depthshade=False, zorder=5)
    equal_3d(ax, np.vstack([pos.reshape(-1, 3), meet[None]]))
    label_3d(ax)
    auto_view(ax, pos.reshape(-1, 3))
    panel(ax, "c")
    right = fig.add_subplot(1, 2, 2)
    _objective_panel(right, results, [(key, METHOD_STYLE["exact"])])
    panel(right, "d")
    figure_legend(fig, agent_handles(pos.shape[1]) + marker_handles(goal=False) + [
        Line2D([], [], ls="", marker="*", color="white", markeredgecolor="black", markersize=9,
               label="meeting point, eq. (26)")], ncol=6)
    caption = (
        f"Fig. 6c-d: greedy feedback, four agents move towards their running mean until they meet "
        f"({int(run.steps)} steps). (c) Their paths and the unique meeting point of eq. (26) (star). (d) The "
        "spread V = 1/2 sum_i |x_i - mean(x)|^2 against actuation time decreases monotonically.")
    return save(fig, stem, caption)


@styled
def draw_fig7a(results: Results, stem: Path) -> Drawn:
    """LP path length vs N for one problem (left) and relative to T* over problems (right)."""
    lp = lp_table(results)
    fig = Figure(figsize=(PAGE, 2.8), layout="constrained")
    left, right = fig.subplots(1, 2)
    first = lp[lp["repetition"] == lp["repetition"].min()]
    feasible = first[first["feasible"]]
    left.semilogx(feasible["N"], feasible["plan_duration"], "o-", color="black", ms=3.5,
                  label="LP(N), total path length")
    bad = first[~first["feasible"]]
    if len(bad):
        left.semilogx(bad["N"], np.full(len(bad), feasible["plan_duration"].max()), "x", color=VERMILLION, ms=6,
                      label="LP infeasible")
    t_star = float(first["optimal_time"].iloc[0])
    left.axhline(t_star, color=VERMILLION, ls="--", lw=1.0, label=f"T* = {t_star:.4g} (minimum time)")
    left.set_xlabel("number N of candidate rotations")
    left.set_ylabel(f"total path length {LEN}")
    left.grid(alpha=0.3)
    left.legend(loc="upper right")
    panel(left, "a")
    ok = lp[lp["feasible"]]
    problems = lp["repetition"].nunique()
    for _, group in ok.groupby("repetition"):
        right.loglog(group["N"], (100.0 * (group["time_ratio"] - 1.0)).clip(lower=1e-6), color="0.65", lw=0.7)
    right.plot([], [], color="0.65", lw=0.7, label=f"each of the {problems} problems, where feasible")
    complete = lp_complete(lp)  # the problems the claims average over
    mean = 100.0 * (complete.mean(axis=0) - 1.0)
    right.loglog(mean.index, mean.to_numpy(), "o-", color="black", lw=1.4, ms=3.5,
                 label=f"mean over the {len(complete)} problems feasible at every N shown")
    if 200 in mean.index:
        right.annotate(f"N = 200: {mean.loc[200]:.2g} % above T*", (200, mean.loc[200]), xytext=(-20, -22),
                       textcoords="offset points", ha="right", arrowprops={"arrowstyle": "-", "color": "0.4",
                                                                           "lw": 0.6})
    right.set_xlabel("number N of candidate rotations")
    right.set_ylabel("LP(N) path length above T* (%)")
    for ax in (left, right):
        plain_log_ticks(ax)
    right.grid(alpha=0.3)
    legend_above(right)
    panel(right, "b")
    infeasible = lp[~lp["feasible"]].groupby("N").size()
    caption = (
        "Fig. 7a: open-loop LP path length against the number N of candidate rotations. (a) One problem: the "
        "total path length of the LP plan decreases monotonically with N towards the minimum time T* = s1 + s2 - "
        "sign(det S) s3 (dashed). (b) How far above T* every problem's LP plan is (log scale; grey: each of the "
        f"{problems} problems where its LP is feasible; black: the mean over the {len(complete)} problems whose LP "
        "is feasible at every N drawn, the set the claims are checked on)"
        + (". LP infeasible: " + ", ".join(f"N = {n} on {c} of {problems}" for n, c in infeasible.items())
           if len(infeasible) else "") + ".")
    return save(fig, stem, caption)


@styled
def draw_fig7b(results: Results, stem: Path) -> Drawn:
    """Objective vs time of the three feedback methods on one problem; times to converge over problems."""
    methods = [m for m in ("random", "lp_select", "greedy") if m in set(results.runs["variant"])]
    fig = Figure(figsize=(PAGE, 2.8), layout="constrained")
    left, right = fig.subplots(1, 2)
    _objective_panel(left, results, [(results.run(m).run_key, METHOD_STYLE[m]) for m in methods])
    panel(left, "a")
    times = converged_times(results, methods)
    both = times.dropna()
    jitter = np.random.default_rng(0).uniform(-0.12, 0.12, len(both))  # one offset per problem, for legibility
    for j, (_, row) in enumerate(both.iterrows()):
        right.plot(np.arange(len(methods)) + jitter[j], row.to_numpy(), color="0.8", lw=0.5, zorder=0)
    for x, m in enumerate(methods):
        y = both[m].to_numpy()
        right.scatter(x + jitter, y, color=METHOD_STYLE[m]["color"], alpha=0.8, s=12, lw=0, zorder=2)
        right.hlines(y.mean() if len(y) else np.nan, x - 0.3, x + 0.3, color=METHOD_STYLE[m]["color"], lw=2,
                     zorder=3)
    right.set_xticks(range(len(methods)), [METHOD_STYLE[m]["label"] for m in methods])
    right.set_xlim(-0.5, len(methods) - 0.5)
    right.set_ylabel("actuation time to converge (time units)")
    right.grid(alpha=0.3, axis="y")
    panel(right, "b")
    caption = (
        "Fig. 7b: feedback control of three agents with (i) random rotations, (ii) the rotations selected by "
        "linear programming and (iii) greedy optimal rotations. (a) The objective against actuation time on one "
        f"problem. (b) The actuation time to converge on each of the {len(both)} of {len(times)} problems on "
        "which all three methods converge (dots, joined per problem; bars: the means).")
    return save(fig, stem, caption)


def _mc_panel(ax, results: Results, variants: list[str]) -> list[str]:
    """The objective of the variants' runs, median and 10-90 % band; what was drawn, in words."""
    keys = {v: list(results.select(v)["run_key"]) for v in variants}
    tol = float(results.task(keys[variants[0]][0]).spec.controller.tol)
    grid = np.linspace(0.0, max(results.curve(k)[0][-1] for ks in keys.values() for k in ks), 600)
    words = []
    for v in variants:
        values = resample(results, keys[v], grid)
        style = METHOD_STYLE[v]
        deterministic = np.allclose(values, values[0], rtol=1e-12, atol=0)
        if deterministic:  # every repetition is the same run: draw it once, and where it stopped
            run = results.select(v).iloc[0]
            t, vv = results.curve(run.run_key)
            ax.semilogy(t, vv, color=style["color"], lw=1.4, label=f"{style['label']} (deterministic)")
            ax.semilogy([t[-1], grid[-1]], [vv[-1], vv[-1]], color=style["color"], lw=0.8, ls=":")
            ax.plot(t[-1], vv[-1], "X", color=style["color"], ms=6, mec="black", mew=0.5)
            stop = "converges" if run.status == "converged" else run.status
            words.append(f"{style['label']}: every run is the same deterministic run (line), which {stop} at "
                         f"t = {t[-1]:.3g} (cross), V = {vv[-1]:.3g}")
        else:
            median_band(ax, grid, values, style, label=f"{style['label']}: median of {len(keys[v])} runs")
            words.append(f"{style['label']}: the median over {len(keys[v])} runs (line) and the "
                         f"{100 * BAND[0]:g}-{100 * BAND[1]:g} % quantile band (shaded)")
    _objective_axes(ax, tol, f"tol = {tol:g}")
    return words


def _time_hist(ax, results: Results, variants: list[str]) -> None:
    for v in variants:
        runs = results.select(v)
        done = runs[runs["status"] == "converged"]["total_time"].to_numpy()
        style = METHOD_STYLE[v]
        if len(done) and np.ptp(done) < 1e-9:
            ax.axvline(done[0], color=style["color"], lw=1.4, label=f"{style['label']}: {done[0]:.4g}")
        elif len(done):
            ax.hist(done, bins=min(15, max(5, len(done) // 3)), color=style["color"], alpha=0.5,
                    label=f"{style['label']}:\n{len(done)}/{len(runs)} converged, mean {done.mean():.4g}")
        else:
            ax.plot([], [], color=style["color"], label=f"{style['label']}: none of {len(runs)} converged")
    ax.set_xlabel("actuation time to converge (time units)")
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)
    legend_above(ax)


def _monte_carlo_figure(results: Results, stem: Path, variants: list[str], histogram: list[str],
                        caption: str) -> Drawn:
    """Objective median and band of the variants (left) beside a histogram of times to converge."""
    fig = Figure(figsize=(PAGE, 3.0), layout="constrained")
    left, right = fig.subplots(1, 2, width_ratios=[1.5, 1])
    words = _mc_panel(left, results, variants)
    panel(left, "a")
    _time_hist(right, results, histogram)
    panel(right, "b")
    return save(fig, stem, caption.format(objective="; ".join(words)))


@styled
def draw_fig7c(results: Results, stem: Path) -> Drawn:
    """Greedy with and without position noise: objective median and 10-90 % band; times to converge."""
    sigma = results.task(results.run("noisy").run_key).spec.noise.position_sigma
    return _monte_carlo_figure(
        results, stem, ["noiseless", "noisy"], ["noiseless", "noisy"],
        "Fig. 7c: greedy feedback for three agents from the same initial conditions, with and without position "
        f"noise (sigma = {sigma:g} per coordinate and step). (a) The objective against actuation time: "
        "{objective}. The paper draws the mean and standard deviation; on this log axis the mean is dominated by "
        "the runs not yet converged and the mean - std is negative, so the median and quantiles are drawn. "
        "(b) Histogram of the actuation time to converge.")


@styled
def draw_fig7d(results: Results, stem: Path) -> Drawn:
    """Ten agents to the origin with and without thrust perturbations."""
    sigma = results.task(results.run("perturbed").run_key).spec.noise.thrust_sigma
    n = int(results.run("perturbed").n_agents)
    return _monte_carlo_figure(
        results, stem, ["unperturbed", "perturbed"], ["perturbed"],
        f"Fig. 7d: {n} agents to the origin by greedy feedback from the same initial conditions, with and without "
        f"thrust perturbations (eq. 36, sigma = {sigma:g}). (a) The objective against actuation time: "
        "{objective}. Without perturbations greedy control is trapped in a local minimum. The paper draws the "
        "mean and standard deviation; on this log axis the median and quantiles are drawn instead. (b) Histogram "
        "of the actuation time to converge with perturbations.")
