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
    LEN,
    METHOD_STYLE,
    T_LABEL,
    V_LABEL,
    agent_color,
    agent_handles,
    auto_view,
    equal_3d,
    goals_3d,
    label_3d,
    marker_handles,
    mean_std,
    paths_3d,
    plain_log_ticks,
    save,
)
from swarmctl.paper.results import Results, converged_times, lp_table, meeting_point, resample, time_grid

# --- Fig. 5 --------------------------------------------------------------------------


def draw_fig5(results: Results, stem: Path) -> list[Path]:
    """Open-loop LP plans for two and three agents; distances to goals against time."""
    variants = sorted(results.runs["variant"].unique(), key=lambda v: int(results.run(v).n_agents))
    fig = Figure(figsize=(12, 10), layout="constrained")
    for col, variant in enumerate(variants):
        run = results.run(variant)
        key = run.run_key
        pos, thrust, goals = results.positions(key), results.thrust(key), results.goal_points(key)
        ax = fig.add_subplot(2, len(variants), col + 1, projection="3d")
        paths_3d(ax, pos)
        ax.plot([], [], ls="")  # keep colour cycle untouched
        scale = 0.06 * np.ptp(np.vstack([pos.reshape(-1, 3), goals]), axis=0).max()
        for k in range(len(pos) - 1):  # thrust for the coming segment
            for i in range(pos.shape[1]):
                ax.quiver(*pos[k, i], *(scale * thrust[k + 1, i]), color="black", lw=0.8, arrow_length_ratio=0.4)
        ax.scatter(pos[1:-1, :, 0].ravel(), pos[1:-1, :, 1].ravel(), pos[1:-1, :, 2].ravel(), s=6, color="0.2",
                   depthshade=False)
        goals_3d(ax, goals)
        equal_3d(ax, np.vstack([pos.reshape(-1, 3), goals]))
        label_3d(ax)
        auto_view(ax, np.vstack([pos.reshape(-1, 3), goals]))
        ax.set_title(f"({'ab'[col]}) {run.n_agents} agents: LP plan of N_k = {int(run.segments)} segments, "
                     f"T = {run.plan_duration:.4g}", fontsize=10)
        ax.legend(handles=agent_handles(pos.shape[1]) + marker_handles(extra=[
            Line2D([], [], color="black", lw=1, label="thrust of the next segment")]), fontsize=7, loc="upper left")
        bottom = fig.add_subplot(2, len(variants), len(variants) + col + 1)
        t, _ = results.curve(key)
        # Within a segment every agent moves in a straight line at constant speed, so positions
        # interpolate linearly in t between the recorded steps (exactly); distances do not.
        fine = np.unique(np.concatenate([np.linspace(t[k], t[k + 1], 25) for k in range(len(t) - 1)] + [t]))
        for i in range(pos.shape[1]):
            path = np.stack([np.interp(fine, t, pos[:, i, j]) for j in range(3)], axis=1)
            bottom.plot(fine, np.linalg.norm(path - goals[i], axis=1), color=agent_color(i), lw=1.8,
                        label=f"agent {i}")
            bottom.plot(t, np.linalg.norm(pos[:, i] - goals[i], axis=1), "o", ms=3, color=agent_color(i))
        bottom.set_xlabel(T_LABEL)
        bottom.set_ylabel(f"distance to goal {LEN}")
        bottom.set_ylim(bottom=-0.02 * bottom.get_ylim()[1])
        bottom.grid(alpha=0.3)
        bottom.legend(fontsize=8)
        bottom.set_title(f"({'cd'[col]}) distance to goal: all reach their goals at the end, t = {t[-1]:.4g}",
                         fontsize=10)
    fig.suptitle("Fig. 5: open-loop control by linear programming (eq. 27), N = 200 candidate rotations")
    return save(fig, stem)


# --- Fig. 6 --------------------------------------------------------------------------


def draw_fig6ab(results: Results, stem: Path) -> list[Path]:
    """(a) three agents to goals by exact greedy feedback; (b) the objective, exact and Nelder-Mead."""
    run = results.run("exact")
    key = run.run_key
    pos, goals = results.positions(key), results.goal_points(key)
    fig = Figure(figsize=(13, 5.6), layout="constrained")
    fig.get_layout_engine().set(wspace=0.12)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    paths_3d(ax, pos)
    goals_3d(ax, goals)
    equal_3d(ax, np.vstack([pos.reshape(-1, 3), goals]))
    label_3d(ax)
    auto_view(ax, pos.reshape(-1, 3))
    ax.set_title(f"(a) three agents reach their goals together ({int(run.steps)} steps)", fontsize=10)
    ax.legend(handles=agent_handles(pos.shape[1]) + marker_handles(), fontsize=8, loc="upper left")
    right = fig.add_subplot(1, 2, 2)
    for variant in ("exact", "nelder_mead"):
        if variant in set(results.runs["variant"]):
            t, v = results.curve(results.run(variant).run_key)
            style = METHOD_STYLE[variant]
            right.semilogy(t, v, color=style["color"], ls=style["ls"], lw=2, label=style["label"])
    right.axhline(float(results.task(key).spec.controller.tol), color="0.5", lw=0.8, ls=":", label="tol")
    right.set_xlabel(T_LABEL)
    right.set_ylabel(V_LABEL)
    right.grid(alpha=0.3)
    right.legend()
    right.set_title("(b) the objective decreases monotonically", fontsize=10)
    fig.suptitle("Fig. 6a-b: greedy feedback (eq. 33 with the step of eq. 31), three agents to goals")
    return save(fig, stem)


def draw_fig6cd(results: Results, stem: Path) -> list[Path]:
    """(c) four agents meet at their running mean, at eq. (26)'s point; (d) the objective."""
    run = results.run()
    key = run.run_key
    pos = results.positions(key)
    meet = meeting_point(results, key)
    fig = Figure(figsize=(13, 5.6), layout="constrained")
    fig.get_layout_engine().set(wspace=0.12)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    paths_3d(ax, pos)
    ax.scatter(*meet, s=260, marker="*", color="white", edgecolor="black", linewidth=1.0, depthshade=False, zorder=5)
    equal_3d(ax, np.vstack([pos.reshape(-1, 3), meet[None]]))
    label_3d(ax)
    auto_view(ax, pos.reshape(-1, 3))
    ax.set_title(f"(c) four agents meet ({int(run.steps)} steps)", fontsize=10)
    ax.legend(handles=agent_handles(pos.shape[1]) + marker_handles(goal=False, extra=[
        Line2D([], [], ls="", marker="*", color="white", markeredgecolor="black", markersize=14,
               label="meeting point, eq. (26)")]), fontsize=8, loc="upper left")
    right = fig.add_subplot(1, 2, 2)
    t, v = results.curve(key)
    right.semilogy(t, v, color="black", lw=2, label=METHOD_STYLE["exact"]["label"])
    right.axhline(float(results.task(key).spec.controller.tol), color="0.5", lw=0.8, ls=":", label="tol")
    right.set_xlabel(T_LABEL)
    right.set_ylabel(V_LABEL)
    right.grid(alpha=0.3)
    right.legend()
    right.set_title(r"(d) the spread V = $\frac{1}{2}\sum_i |x_i - \bar{x}|^2$ decreases monotonically", fontsize=10)
    fig.suptitle("Fig. 6c-d: greedy feedback, four agents meet at their running mean")
    return save(fig, stem)


# --- Fig. 7 --------------------------------------------------------------------------


def draw_fig7a(results: Results, stem: Path) -> list[Path]:
    """LP path length vs N for one problem (left) and relative to T* over problems (right)."""
    lp = lp_table(results)
    fig = Figure(figsize=(12, 5), layout="constrained")
    left, right = fig.subplots(1, 2)
    first = lp[lp["repetition"] == lp["repetition"].min()]
    feasible = first[first["feasible"]]
    left.semilogx(feasible["N"], feasible["plan_duration"], "o-", color="black", label="LP(N), total path length")
    bad = first[~first["feasible"]]
    if len(bad):
        left.semilogx(bad["N"], np.full(len(bad), feasible["plan_duration"].max()), "x", color="tab:red", ms=9,
                      label="LP infeasible")
    t_star = float(first["optimal_time"].iloc[0])
    left.axhline(t_star, color="tab:red", ls="--", label=f"T* = {t_star:.4g} (minimum time, all rotations)")
    left.set_xlabel("number N of candidate rotations")
    left.set_ylabel(f"total path length {LEN}")
    left.grid(alpha=0.3)
    left.legend(fontsize=9)
    left.set_title("(a) one problem", fontsize=10)
    ok = lp[lp["feasible"]].assign(excess=lambda f: 100.0 * (f["time_ratio"] - 1.0))
    for _, group in ok.groupby("repetition"):
        right.loglog(group["N"], group["excess"].clip(lower=1e-6), color="0.65", lw=0.8, alpha=0.7)
    right.plot([], [], color="0.65", lw=0.8, label="each problem")
    stats = ok.groupby("N")["excess"].agg(["mean", "count"])
    right.loglog(stats.index, stats["mean"], "o-", color="black", lw=2,
                 label=f"mean over the problems feasible at N ({lp['repetition'].nunique()} problems)")
    if 200 in stats.index:
        right.annotate(f"N = 200: {stats.loc[200, 'mean']:.2g} % above T*", (200, stats.loc[200, "mean"]),
                       xytext=(12, 18), textcoords="offset points", fontsize=9,
                       arrowprops={"arrowstyle": "-", "color": "0.4"})
    right.set_xlabel("number N of candidate rotations")
    right.set_ylabel("LP(N) path length above T* (%)")
    left.set_xscale("log")
    for ax in (left, right):
        plain_log_ticks(ax)
    right.grid(alpha=0.3)
    right.legend(fontsize=9)
    right.set_title("(b) how far above the minimum time T*, every problem (log scale)", fontsize=10)
    fig.suptitle("Fig. 7a: open-loop LP path length against the number of candidate rotations")
    return save(fig, stem)


def draw_fig7b(results: Results, stem: Path) -> list[Path]:
    """Objective vs time of the three feedback methods on one problem; times to converge over problems."""
    methods = [m for m in ("random", "lp_select", "greedy") if m in set(results.runs["variant"])]
    fig = Figure(figsize=(12, 5), layout="constrained")
    left, right = fig.subplots(1, 2)
    for m in methods:
        t, v = results.curve(results.run(m).run_key)
        style = METHOD_STYLE[m]
        left.semilogy(t, v, color=style["color"], lw=2, label=style["label"])
    tol = float(results.task(results.run(methods[0]).run_key).spec.controller.tol)
    left.axhline(tol, color="0.5", ls=":", lw=0.8, label="tol")
    left.set_xlabel(T_LABEL)
    left.set_ylabel(V_LABEL)
    left.grid(alpha=0.3)
    left.legend()
    left.set_title("(a) one problem", fontsize=10)
    times = converged_times(results, methods)
    both = times.dropna()
    jitter = np.random.default_rng(0).uniform(-0.12, 0.12, len(both))  # one offset per problem, for legibility
    for j, (_, row) in enumerate(both.iterrows()):
        right.plot(np.arange(len(methods)) + jitter[j], row.to_numpy(), color="0.8", lw=0.6, zorder=0)
    for x, m in enumerate(methods):
        y = both[m].to_numpy()
        right.scatter(x + jitter, y, color=METHOD_STYLE[m]["color"], alpha=0.7, s=22, zorder=2)
        right.hlines(y.mean() if len(y) else np.nan, x - 0.3, x + 0.3, color=METHOD_STYLE[m]["color"], lw=3,
                     zorder=3)
    right.set_xticks(range(len(methods)), [METHOD_STYLE[m]["label"] for m in methods])
    right.set_ylabel("actuation time to converge (time units)")
    right.grid(alpha=0.3, axis="y")
    right.set_title(f"(b) {len(both)} of {len(times)} problems on which all three converge (bar: mean)",
                    fontsize=10)
    fig.suptitle("Fig. 7b: feedback with random, LP-selected and greedy rotations, three agents")
    return save(fig, stem)


def _mc_panel(ax, results: Results, variants: list[str], repeat_label: str) -> None:
    keys = {v: list(results.select(v)["run_key"]) for v in variants}
    tol = float(results.task(keys[variants[0]][0]).spec.controller.tol)
    grid = time_grid(results, [k for ks in keys.values() for k in ks])
    for v in variants:
        values = resample(results, keys[v], grid)
        style = METHOD_STYLE[v]
        deterministic = np.allclose(values, values[0], rtol=1e-12, atol=0)
        if deterministic:  # every repetition is the same run: draw it once, and where it stopped
            run = results.select(v).iloc[0]
            t, vv = results.curve(run.run_key)
            ax.semilogy(t, vv, color=style["color"], lw=2, label=f"{style['label']} (deterministic)")
            ax.semilogy([t[-1], grid[-1]], [vv[-1], vv[-1]], color=style["color"], lw=1, ls=":")
            ax.plot(t[-1], vv[-1], "X", color=style["color"], ms=9, mec="black")
            if run.status != "converged":  # say where and why it stopped short
                ax.annotate(f"{run.status} at t = {t[-1]:.3g}, V = {vv[-1]:.3g}", (t[-1], vv[-1]), xytext=(10, 8),
                            textcoords="offset points", fontsize=9, color=style["color"])
        else:
            mean_std(ax, grid, values, style, label=f"{style['label']}: mean $\\pm$ std of {len(keys[v])} "
                                                      f"{repeat_label}", floor=tol / 10)
    ax.axhline(tol, color="0.5", ls=":", lw=0.8, label=f"tol = {tol:g}")
    ax.set_xlabel(T_LABEL)
    ax.set_ylabel(V_LABEL)
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9)


def _time_hist(ax, results: Results, variants: list[str]) -> None:
    for v in variants:
        runs = results.select(v)
        done = runs[runs["status"] == "converged"]["total_time"].to_numpy()
        style = METHOD_STYLE[v]
        if len(done) and np.ptp(done) < 1e-9:
            ax.axvline(done[0], color=style["color"], lw=2, label=f"{style['label']}: {done[0]:.4g}")
        elif len(done):
            ax.hist(done, bins=min(15, max(5, len(done) // 3)), color=style["color"], alpha=0.5,
                    label=f"{style['label']}: {len(done)}/{len(runs)} converged, mean {done.mean():.4g}")
        else:
            ax.plot([], [], color=style["color"], label=f"{style['label']}: none of {len(runs)} converged")
    ax.set_xlabel("actuation time to converge (time units)")
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9)


def _monte_carlo_figure(results: Results, stem: Path, variants: list[str], histogram: list[str],
                        left_title: str, right_title: str, title: str) -> list[Path]:
    """Objective mean +- std of the variants (left) beside a histogram of times to converge."""
    fig = Figure(figsize=(12, 5), layout="constrained")
    left, right = fig.subplots(1, 2, width_ratios=[1.5, 1])
    _mc_panel(left, results, variants, "runs")
    left.set_title(left_title, fontsize=10)
    _time_hist(right, results, histogram)
    right.set_title(right_title, fontsize=10)
    fig.suptitle(title)
    return save(fig, stem)


def draw_fig7c(results: Results, stem: Path) -> list[Path]:
    """Greedy with and without position noise: objective mean +- std; times to converge."""
    sigma = results.task(results.run("noisy").run_key).spec.noise.position_sigma
    return _monte_carlo_figure(
        results, stem, ["noiseless", "noisy"], ["noiseless", "noisy"],
        f"(a) objective, position noise $\\sigma$ = {sigma:g} per coordinate and step", "(b) time to converge",
        "Fig. 7c: greedy feedback for three agents with and without position noise (same initial conditions)")


def draw_fig7d(results: Results, stem: Path) -> list[Path]:
    """Ten agents to the origin with and without thrust perturbations."""
    sigma = results.task(results.run("perturbed").run_key).spec.noise.thrust_sigma
    return _monte_carlo_figure(
        results, stem, ["unperturbed", "perturbed"], ["perturbed"],
        f"(a) objective; thrust perturbations (eq. 36) $\\sigma$ = {sigma:g}",
        "(b) time to converge with perturbations",
        "Fig. 7d: ten agents to the origin by greedy feedback (same initial conditions)")


