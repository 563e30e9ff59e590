"""The paper's figures, drawn from results directories with matplotlib (headless).

Everything plotted comes from a results directory that ``swarmctl run`` (or
``swarmctl reproduce``) wrote: the Parquet datasets ``runs/``, ``steps/`` and
``trajectories/``, and ``manifest.json``. The only thing the tables do not hold is
where the goals are (sampled goal targets); :meth:`Results.problem` rebuilds a run's
initial problem from the resolved spec in the manifest and its seed material
(``swarmctl.experiment.build.build``, deterministic), and checks that it starts where the
trajectories table says the run started.

Conventions shared by every figure:

* agent ``i`` is drawn in ``tab10`` colour ``i % 10``, the palette of the Rerun
  recordings (``swarmctl.io.recording.PALETTE``), and labelled ``agent i`` (0-based, as
  in the tables and the recordings);
* starts are filled circles, ends small filled dots, goals green rings (the
  recordings' goal colour);
* time is actuation time (translation time; rotations take none), distances are in
  the model's length units, the objective ``V = 1/2 |C x - d|^2`` in length units
  squared; thrust speeds are 1 (length unit per time unit) unless a spec says otherwise.

No pyplot: figures are ``matplotlib.figure.Figure`` objects saved directly, so importing
this module never touches a global backend or opens a window.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib import colormaps
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, MaxNLocator
from scipy.spatial.transform import Rotation

from swarmctl.theory import meeting

TAB10 = colormaps["tab10"]
GOAL_COLOR = (0.0, 200 / 255, 0.0)  # the recordings' goal colour
T_LABEL = "actuation time t (time units)"
V_LABEL = "objective V (length units$^2$)"
LEN = "(length units)"

#: Colours and labels of the methods compared in Fig. 6b and 7 (never agent colours).
METHOD_STYLE = {
    "exact": {"color": "black", "ls": "-", "label": "greedy, exact (Wahba)"},
    "nelder_mead": {"color": "tab:gray", "ls": "--", "label": "greedy, Nelder-Mead (reference)"},
    "greedy": {"color": "black", "ls": "-", "label": "greedy (iii)"},
    "lp_select": {"color": "tab:purple", "ls": "-", "label": "LP-selected (ii)"},
    "random": {"color": "tab:olive", "ls": "-", "label": "random (i)"},
    "noiseless": {"color": "black", "ls": "-", "label": "without noise"},
    "noisy": {"color": "tab:blue", "ls": "-", "label": "with position noise"},
    "unperturbed": {"color": "tab:red", "ls": "-", "label": "without perturbations"},
    "perturbed": {"color": "tab:blue", "ls": "-", "label": "with thrust perturbations"},
}


def agent_color(i: int):
    """Agent ``i``'s colour: ``tab10`` entry ``i % 10``, as in the Rerun recordings."""
    return TAB10(int(i) % 10)


# --- reading a results directory ---------------------------------------------------


class ResultsError(ValueError):
    """A results directory that is missing or lacks what a figure needs."""


@dataclass
class Results:
    """One results directory: its datasets as DataFrames and its manifest."""

    path: Path
    manifest: dict
    runs: pd.DataFrame
    steps: pd.DataFrame
    trajectories: pd.DataFrame | None
    _cache: dict = field(default_factory=dict, repr=False)

    @classmethod
    def load(cls, path: str | Path) -> Results:
        path = Path(path)
        manifest_path = path / "manifest.json"
        if not manifest_path.is_file() or not (path / "runs").is_dir() or not (path / "steps").is_dir():
            raise ResultsError(f"Expected a results directory with manifest.json, runs/ and steps/, got {path}")
        manifest = json.loads(manifest_path.read_text())
        runs = pd.read_parquet(path / "runs")
        steps = pd.read_parquet(path / "steps").sort_values(["run_key", "step"], kind="stable")
        trajectories = None
        if (path / "trajectories").is_dir():
            trajectories = pd.read_parquet(path / "trajectories").sort_values(["run_key", "step", "agent"],
                                                                               kind="stable")
        return cls(path, manifest, runs, steps, trajectories)

    @property
    def experiment(self) -> str:
        return self.manifest.get("experiment", self.path.name)

    # --- rows -------------------------------------------------------------------

    def select(self, variant: str | None = None) -> pd.DataFrame:
        """The runs of one variant (all runs for None), by repetition."""
        runs = self.runs if variant is None else self.runs[self.runs["variant"] == variant]
        return runs.sort_values(["grid_index", "repetition"], kind="stable")

    def run(self, variant: str | None = None, repetition: int = 0) -> pd.Series:
        runs = self.select(variant)
        runs = runs[runs["repetition"] == repetition]
        if runs.empty:
            raise ResultsError(f"{self.path}: no run of variant {variant!r}, repetition {repetition}")
        return runs.iloc[0]

    @cached_property
    def _steps_by_run(self) -> dict[str, pd.DataFrame]:
        return {key: frame for key, frame in self.steps.groupby("run_key", sort=False)}

    @cached_property
    def _traj_by_run(self) -> dict[str, pd.DataFrame]:
        if self.trajectories is None:
            return {}
        return {key: frame for key, frame in self.trajectories.groupby("run_key", sort=False)}

    def curve(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        """``(t, V)`` after each step of a run, step 0 first."""
        frame = self._steps_by_run[key]
        return frame["t"].to_numpy(), frame["objective"].to_numpy()

    def orientation(self, key: str, step: int = 0) -> np.ndarray:
        """The orientation R (body -> world) after ``step``, from the steps table's quaternion."""
        frame = self._steps_by_run[key]
        row = frame[frame["step"] == step].iloc[0]
        return Rotation.from_quat([row.qx, row.qy, row.qz, row.qw]).as_matrix()

    def _agents(self, key: str, columns: list[str]) -> np.ndarray:
        if key not in self._traj_by_run:
            raise ResultsError(f"{self.path}: run {key} has no trajectories (record.trajectories: false?)")
        frame = self._traj_by_run[key]
        n = int(frame["agent"].max()) + 1
        values = frame[columns].to_numpy()
        return values.reshape(-1, n, len(columns))

    def positions(self, key: str, dim: int = 3) -> np.ndarray:
        """Positions ``(steps + 1, n, dim)`` of a run (planar runs: ``dim = 2``)."""
        return self._agents(key, ["x", "y", "z"][:dim])

    def thrust(self, key: str, dim: int = 3) -> np.ndarray:
        """World-frame thrust ``R v_i`` ``(steps + 1, n, dim)``."""
        return self._agents(key, ["thrust_x", "thrust_y", "thrust_z"][:dim])

    # --- the problem behind a run -------------------------------------------------

    @cached_property
    def _tasks(self) -> dict:
        from swarmctl.experiment.loader import RawSpec
        from swarmctl.experiment.sweep import expand

        plan = expand(RawSpec(self.manifest["spec"], f"{self.path / 'manifest.json'}", {}, {}))
        return {task.key: task for task in plan.tasks}

    def task(self, key: str):
        """The run's task (resolved spec and seed material), re-expanded from the manifest."""
        try:
            return self._tasks[key]
        except KeyError:
            raise ResultsError(f"{self.path}: run {key} is not in the manifest's plan") from None

    def problem(self, key: str):
        """The run's initial problem (state, goal), rebuilt from the manifest; checked
        against the run's first row in the trajectories table when there is one."""
        if key in self._cache:
            return self._cache[key]
        from swarmctl.experiment.build import build

        task = self.task(key)
        problem = build(task.spec, task.spawn_key)
        if key in self._traj_by_run:
            dim = task.spec.swarm.dim
            start = self.positions(key, dim)[0]
            if not np.allclose(start, problem.state.positions, rtol=0, atol=1e-9):
                raise ResultsError(f"{self.path}: run {key} rebuilt from the manifest does not start where its "
                                   "trajectories table starts (was the code changed since it ran?)")
        self._cache[key] = problem
        return problem

    def goal_points(self, key: str) -> np.ndarray:
        """Goal markers of a run (fixed targets, the origin), ``(k, dim)``; empty for meeting goals."""
        return np.asarray(self.problem(key).goal.markers, dtype=float)


# --- helpers -----------------------------------------------------------------------


def resample(results: Results, keys: list[str], grid: np.ndarray) -> np.ndarray:
    """Objective of each run on a common time grid, ``(len(keys), len(grid))``.

    Runs take steps of different lengths, so their ``(t_k, V_k)`` samples do not line
    up. Each run is linearly interpolated between its recorded steps (``np.interp``:
    within one hold V is a convex quadratic in t, so the straight segment lies on or
    above the true curve) and, after its last step, held at its final value (a run that
    converged or stalled stays there). Means and standard deviations over runs are taken
    on these rows, point by point.
    """
    rows = []
    for key in keys:
        t, v = results.curve(key)
        rows.append(np.interp(grid, t, v, right=v[-1]))
    return np.array(rows)


def time_grid(results: Results, keys: list[str], points: int = 600) -> np.ndarray:
    end = max(results.curve(k)[0][-1] for k in keys)
    return np.linspace(0.0, end, points)


def _save(fig: Figure, stem: Path) -> list[Path]:
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".pdf")]
    fig.savefig(paths[0], dpi=150)
    fig.savefig(paths[1])
    return paths


def _equal_3d(ax, points: np.ndarray, pad: float = 0.05) -> None:
    """Equal scale on the three axes, around ``points`` ``(k, 3)``."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    margin = pad * span.max()
    lo, hi = lo - margin, hi + margin
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo))


def _auto_view(ax, points: np.ndarray, elev: float = 22) -> None:
    """Look across the longer of the x and y extents (the motion spreads most that way)."""
    span = np.ptp(points, axis=0)
    ax.view_init(elev=elev, azim=-62 if span[0] >= span[1] else -28)


def _label_3d(ax) -> None:
    ax.set_xlabel(f"x {LEN}", labelpad=6)
    ax.set_ylabel(f"y {LEN}", labelpad=6)
    ax.set_zlabel(f"z {LEN}", labelpad=6)
    ax.tick_params(labelsize=7)


def _paths_3d(ax, positions: np.ndarray, *, ends: bool = True, lw: float = 1.5, start_size: float = 40) -> None:
    """Each agent's path, start (circle) and end (dot), in its colour."""
    for i in range(positions.shape[1]):
        path = positions[:, i]
        c = agent_color(i)
        ax.plot(path[:, 0], path[:, 1], path[:, 2], color=c, lw=lw, label=f"agent {i}")
        ax.scatter(*path[0], color=c, s=start_size, edgecolor="black", linewidth=0.6, depthshade=False)
        if ends:
            ax.scatter(*path[-1], color=c, s=12, depthshade=False)


def _goals_3d(ax, goals: np.ndarray) -> None:
    if len(goals):
        ax.scatter(goals[:, 0], goals[:, 1], goals[:, 2], s=150, facecolors="none", edgecolors=[GOAL_COLOR],
                   linewidths=2.0, depthshade=False)


def _plain_log_ticks(ax, minor_y: bool = False) -> None:
    """Tick labels 0.5, 1, 2 instead of 5 x 10^-1 on log axes (minor ones 2 and 5 on x, and on y if asked)."""
    fmt = FuncFormatter(lambda y, _: f"{y:g}")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(fmt)
    for axis in (ax.xaxis, ax.yaxis) if minor_y else (ax.xaxis,):
        axis.set_minor_formatter(FuncFormatter(lambda y, _: f"{y:g}" if f"{y:.1g}"[0] in "25" else ""))


def _marker_handles(goal: bool = True, extra: list | None = None) -> list:
    handles = [Line2D([], [], ls="", marker="o", color="white", markeredgecolor="black", markersize=7,
                      label="start")]
    if goal:
        handles.append(Line2D([], [], ls="", marker="o", markerfacecolor="none", markeredgecolor=GOAL_COLOR,
                              markeredgewidth=2, markersize=10, label="goal"))
    return handles + (extra or [])


def _agent_handles(n: int) -> list:
    return [Line2D([], [], color=agent_color(i), lw=2, label=f"agent {i}") for i in range(n)]


def _mean_std(ax, grid, values, style: dict, label: str | None = None, floor: float | None = None) -> None:
    """Mean line and a +-1 std band; on a log axis the band's lower edge is clipped at
    ``floor`` where the std exceeds the mean (the band then runs off the bottom)."""
    mean, std = values.mean(axis=0), values.std(axis=0)
    lower = mean - std
    if floor is not None:
        lower = np.maximum(lower, floor)
    ax.fill_between(grid, lower, mean + std, color=style["color"], alpha=0.2, lw=0)
    ax.plot(grid, mean, color=style["color"], ls=style.get("ls", "-"), lw=2, label=label or style["label"])


# --- Fig. 2 --------------------------------------------------------------------------


def draw_fig2(results: Results, stem: Path) -> list[Path]:
    """Planar pairwise meeting points (left) and a run bringing two agents together (right)."""
    run = results.run()
    key = run.run_key
    pos = results.positions(key, 2)
    thrust = results.thrust(key, 2)
    pairs = meeting.pairwise_meeting_points(pos[0], thrust[0])
    a, b = results.task(key).spec.goal.agents
    n = pos.shape[1]
    everything = np.vstack([pos.reshape(-1, 2), np.array([p for _, _, p, _ in pairs]).reshape(-1, 2)])
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    span = float((hi - lo).max())
    lo, hi = lo - 0.13 * span, hi + 0.13 * span
    arrow = 0.09 * span / max(float(np.linalg.norm(thrust[0], axis=1).max()), 1e-12)

    fig = Figure(figsize=(13, 5.4), layout="constrained")
    left, right = fig.subplots(1, 2)
    for ax in (left, right):
        for i in range(n):
            ax.scatter(*pos[0, i], s=150, color=agent_color(i), edgecolor="black", zorder=4)
            if ax is left:  # the initial headings; in (b) the rotation turns them all first
                ax.annotate("", xy=pos[0, i] + arrow * thrust[0, i], xytext=pos[0, i], annotation_clip=False,
                            arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 1.3, "shrinkA": 0, "shrinkB": 0},
                            zorder=5)
        ax.set_aspect("equal")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_xlabel(f"x {LEN}")
        ax.set_ylabel(f"y {LEN}")
        ax.grid(alpha=0.25)
    for i, j, p, _ in pairs:
        left.scatter(*p, s=180, color="0.65", alpha=0.85, edgecolor="0.3", zorder=2)
        left.annotate(f"{i},{j}", p, xytext=(7, 6), textcoords="offset points", fontsize=8, color="0.2")
    left.set_title(f"(a) {len(pairs)} = n(n-1)/2 pairwise meeting points (eq. 3)", fontsize=11)
    thrust_handle = Line2D([], [], color="black", marker=r"$\rightarrow$", ls="", markersize=14,
                           label="thrust (heading)")
    left.legend(handles=_agent_handles(n) + [
        Line2D([], [], ls="", marker="o", color="0.65", markeredgecolor="0.3", markersize=11,
               label="meeting point of agents i,j"), thrust_handle],
        loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    meet = next(p for i, j, p, _ in pairs if {i, j} == {a, b})
    for i in range(n):
        mine = i in (a, b)
        right.plot(pos[:, i, 0], pos[:, i, 1], color=agent_color(i), lw=2.2 if mine else 1.4,
                   ls="-" if mine else ":", zorder=3)
        right.scatter(*pos[-1, i], s=30, color=agent_color(i), zorder=3)
    right.scatter(*meet, s=420, marker="*", color="white", edgecolor="black", zorder=6)
    right.set_title(f"(b) a shared rotation, then a translation: agents {a} and {b} meet", fontsize=11)
    right.legend(handles=_agent_handles(n) + [
        Line2D([], [], ls="", marker="*", color="white", markeredgecolor="black", markersize=15,
               label=f"meeting point of {a},{b} (eq. 3)"),
        Line2D([], [], color="0.3", lw=2.2, label=f"agents {a}, {b}: goal 'meet'"),
        Line2D([], [], color="0.3", lw=1.4, ls=":", label="the others: free"),
        Line2D([], [], ls="", marker="o", color="0.3", markersize=5, label="end")],
        loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.suptitle("Fig. 2: planar agents under one shared rotation (eq. 1)")
    return _save(fig, stem)


# --- Fig. 3 --------------------------------------------------------------------------


def draw_fig3(results: Results, stem: Path) -> list[Path]:
    """Top: planar circles of radius |v|/w; bottom: 3D helices under revolutions about local x."""
    planar_key = results.run("planar").run_key
    helix_key = results.run("helix").run_key
    p2 = results.positions(planar_key, 2)
    t2 = results.thrust(planar_key, 2)
    p3 = results.positions(helix_key)
    t3 = results.thrust(helix_key)
    rate = results.task(helix_key).spec.controller.rate
    cycles = results.task(helix_key).spec.controller.cycles

    fig = Figure(figsize=(11, 11.5), layout="constrained")
    top_fig, bottom_fig = fig.subfigures(2, 1, height_ratios=[1, 1.15])
    top = top_fig.subplots()
    for i in range(p2.shape[1]):
        c = agent_color(i)
        top.plot(p2[:, i, 0], p2[:, i, 1], color=c, lw=1.8)
        top.scatter(*p2[0, i], color=c, s=50, edgecolor="black", zorder=3)
        top.annotate("", xy=p2[0, i] + 0.8 * t2[0, i], xytext=p2[0, i],
                     arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 1.0})
    top.set_aspect("equal")
    top.set_xlabel(f"x {LEN}")
    top.set_ylabel(f"y {LEN}")
    top.grid(alpha=0.25)
    top.set_title(f"(top) plane, one revolution about local z at w = {rate:g} rad per time unit: "
                  f"circles of radius |v|/w", fontsize=10)
    top.legend(handles=_agent_handles(p2.shape[1]) + _marker_handles(goal=False, extra=[
        Line2D([], [], color="black", marker=r"$\rightarrow$", ls="", markersize=12, label="initial thrust")]),
        fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax = bottom_fig.add_subplot(projection="3d")
    _paths_3d(ax, p3, lw=1.3)
    for i in range(p3.shape[1]):
        ax.quiver(*p3[0, i], *t3[0, i], color="black", lw=1.0, arrow_length_ratio=0.3, length=1.0)
    # y and z to the same scale; x (the drift direction, much longer) compressed.
    pts = p3.reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, half = (lo[1:] + hi[1:]) / 2, 0.55 * float((hi[1:] - lo[1:]).max())
    ax.set_xlim(lo[0] - 1, hi[0] + 1)
    ax.set_ylim(mid[0] - half, mid[0] + half)
    ax.set_zlim(mid[1] - half, mid[1] + half)
    ax.set_box_aspect((2.4, 1, 1), zoom=1.05)
    _label_3d(ax)
    ax.view_init(elev=18, azim=-72)
    ax.set_title(f"(bottom) space, {cycles} revolutions about local x at w = {rate:g}: helices drifting by "
                 r"$[2\pi v_x/w, 0, 0]$ per revolution (x axis compressed)", fontsize=10)
    ax.legend(handles=_agent_handles(p3.shape[1]) + _marker_handles(goal=False, extra=[
        Line2D([], [], color="black", lw=1, label="initial thrust")]), fontsize=8, loc="upper left",
        bbox_to_anchor=(0.0, 0.95))
    fig.suptitle("Fig. 3: revolving about one local axis")
    return _save(fig, stem)


# --- Fig. 4 --------------------------------------------------------------------------


def fig4_variants(results: Results) -> list[tuple[str, float, str]]:
    """``(variant, rate, frame)`` of the eq. (7) runs."""
    out = []
    for variant in results.runs["variant"].unique():
        spec = results.task(results.run(variant).run_key).spec
        out.append((variant, spec.controller.rate, spec.controller.frame))
    return sorted(out, key=lambda v: (v[2], v[1]))


def draw_fig4(results: Results, stem: Path) -> list[Path]:
    """Left: eq. (7) orbits at w = 1 with agents and thrust redrawn at t = k pi; right: deviation vs w."""
    variants = fig4_variants(results)
    body = [(v, w) for v, w, frame in variants if frame == "body"]
    base_variant, base_rate = body[0]
    key = results.run(base_variant).run_key
    pos = results.positions(key)
    thrust = results.thrust(key)
    substeps = results.task(key).spec.controller.substeps

    fig = Figure(figsize=(13, 6.2), layout="constrained")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    _paths_3d(ax, pos, ends=False, lw=1.4)
    for k in range(substeps, len(pos), substeps):  # after each half revolution: t = k pi / w
        for i in range(pos.shape[1]):
            ax.scatter(*pos[k, i], color=agent_color(i), s=10, depthshade=False)
            ax.quiver(*pos[k, i], *thrust[k, i], color="black", lw=0.8, arrow_length_ratio=0.3)
    _equal_3d(ax, pos.reshape(-1, 3))
    _label_3d(ax)
    ax.view_init(elev=25, azim=-50)
    ax.set_title(f"(a) eq. (7) at w = {base_rate:g}: agents and thrust redrawn at t = k$\\pi$/w", fontsize=10)
    ax.legend(handles=_agent_handles(pos.shape[1]) + _marker_handles(goal=False, extra=[
        Line2D([], [], color="black", lw=1, label="thrust at t = k$\\pi$/w")]), fontsize=7, loc="upper left")
    right = fig.add_subplot(1, 2, 2)
    rates, devs = [], []
    for variant, w in body:
        k = results.run(variant).run_key
        p = results.positions(k)
        rates.append(w)
        devs.append(float(np.linalg.norm(p - p[0], axis=-1).max()))
    rates, devs = np.array(rates), np.array(devs)
    right.loglog(rates, devs, "o", color="black", ms=8, label="largest distance from start (any agent)")
    ref = np.geomspace(rates.min() / 1.3, rates.max() * 1.3, 50)
    right.loglog(ref, devs[0] * rates[0] / ref, "--", color="tab:red", label=r"$\propto 1/w$")
    for w, variant_frame in [(w, v) for v, w, f in variants if f == "world"]:
        k = results.run(variant_frame).run_key
        p = results.positions(k)
        right.loglog([w], [np.linalg.norm(p - p[0], axis=-1).max()], "s", mfc="none", color="tab:blue", ms=10,
                     label="fixed world axes")
    _plain_log_ticks(right, minor_y=True)
    right.set_xlabel("revolution rate w (rad per time unit)")
    right.set_ylabel(f"largest deviation from start {LEN}")
    right.grid(alpha=0.3, which="both")
    right.legend(fontsize=9)
    right.set_title("(b) the deviation scales as 1/w; every agent returns to its start", fontsize=10)
    fig.suptitle("Fig. 4: closed orbits of seven agents under eq. (7)")
    return _save(fig, stem)


# --- Fig. 5 --------------------------------------------------------------------------


def goal_distances(results: Results, key: str) -> np.ndarray:
    """Distance of each agent to its goal after every step, ``(steps + 1, n)`` (points goals)."""
    return np.linalg.norm(results.positions(key) - results.goal_points(key)[None], axis=-1)


def draw_fig5(results: Results, stem: Path) -> list[Path]:
    """Open-loop LP plans for two and three agents; distances to goals against time."""
    variants = sorted(results.runs["variant"].unique(), key=lambda v: int(results.run(v).n_agents))
    fig = Figure(figsize=(12, 10), layout="constrained")
    for col, variant in enumerate(variants):
        run = results.run(variant)
        key = run.run_key
        pos, thrust, goals = results.positions(key), results.thrust(key), results.goal_points(key)
        ax = fig.add_subplot(2, len(variants), col + 1, projection="3d")
        _paths_3d(ax, pos)
        ax.plot([], [], ls="")  # keep colour cycle untouched
        scale = 0.06 * np.ptp(np.vstack([pos.reshape(-1, 3), goals]), axis=0).max()
        for k in range(len(pos) - 1):  # thrust for the coming segment
            for i in range(pos.shape[1]):
                ax.quiver(*pos[k, i], *(scale * thrust[k + 1, i]), color="black", lw=0.8, arrow_length_ratio=0.4)
        ax.scatter(pos[1:-1, :, 0].ravel(), pos[1:-1, :, 1].ravel(), pos[1:-1, :, 2].ravel(), s=6, color="0.2",
                   depthshade=False)
        _goals_3d(ax, goals)
        _equal_3d(ax, np.vstack([pos.reshape(-1, 3), goals]))
        _label_3d(ax)
        _auto_view(ax, np.vstack([pos.reshape(-1, 3), goals]))
        ax.set_title(f"({'ab'[col]}) {run.n_agents} agents: LP plan of N_k = {int(run.segments)} segments, "
                     f"T = {run.plan_time:.4g}", fontsize=10)
        ax.legend(handles=_agent_handles(pos.shape[1]) + _marker_handles(extra=[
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
    return _save(fig, stem)


# --- Fig. 6 --------------------------------------------------------------------------


def draw_fig6ab(results: Results, stem: Path) -> list[Path]:
    """(a) three agents to goals by exact greedy feedback; (b) the objective, exact and Nelder-Mead."""
    run = results.run("exact")
    key = run.run_key
    pos, goals = results.positions(key), results.goal_points(key)
    fig = Figure(figsize=(13, 5.6), layout="constrained")
    fig.get_layout_engine().set(wspace=0.12)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    _paths_3d(ax, pos)
    _goals_3d(ax, goals)
    _equal_3d(ax, np.vstack([pos.reshape(-1, 3), goals]))
    _label_3d(ax)
    _auto_view(ax, pos.reshape(-1, 3))
    ax.set_title(f"(a) three agents reach their goals together ({int(run.steps)} steps)", fontsize=10)
    ax.legend(handles=_agent_handles(pos.shape[1]) + _marker_handles(), fontsize=8, loc="upper left")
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
    return _save(fig, stem)


def meeting_point(results: Results, key: str) -> np.ndarray:
    """Eq. (26)'s meeting point from a run's initial positions and thrusts (trajectories)."""
    return meeting.four_agent_meeting_point(results.positions(key)[0], results.thrust(key)[0])


def draw_fig6cd(results: Results, stem: Path) -> list[Path]:
    """(c) four agents meet at their running mean, at eq. (26)'s point; (d) the objective."""
    run = results.run()
    key = run.run_key
    pos = results.positions(key)
    meet = meeting_point(results, key)
    fig = Figure(figsize=(13, 5.6), layout="constrained")
    fig.get_layout_engine().set(wspace=0.12)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    _paths_3d(ax, pos)
    ax.scatter(*meet, s=260, marker="*", color="white", edgecolor="black", linewidth=1.0, depthshade=False, zorder=5)
    _equal_3d(ax, np.vstack([pos.reshape(-1, 3), meet[None]]))
    _label_3d(ax)
    _auto_view(ax, pos.reshape(-1, 3))
    ax.set_title(f"(c) four agents meet ({int(run.steps)} steps)", fontsize=10)
    ax.legend(handles=_agent_handles(pos.shape[1]) + _marker_handles(goal=False, extra=[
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
    return _save(fig, stem)


# --- Fig. 7 --------------------------------------------------------------------------


def lp_table(results: Results) -> pd.DataFrame:
    """Fig. 7a's runs: one row per (problem, N) with plan time, T* and their ratio."""
    lp = results.runs[results.runs["controller"] == "lp"].copy()
    lp["N"] = [int(results.task(k).spec.controller.rotations) for k in lp["run_key"]]
    lp["feasible"] = lp["solver_status"].isin(["optimal", "optimal_inaccurate"]) & lp["plan_time"].notna()
    return lp.sort_values(["repetition", "N"], kind="stable")


def draw_fig7a(results: Results, stem: Path) -> list[Path]:
    """LP path length vs N for one problem (left) and relative to T* over problems (right)."""
    lp = lp_table(results)
    fig = Figure(figsize=(12, 5), layout="constrained")
    left, right = fig.subplots(1, 2)
    first = lp[lp["repetition"] == lp["repetition"].min()]
    feasible = first[first["feasible"]]
    left.semilogx(feasible["N"], feasible["plan_time"], "o-", color="black", label="LP(N), total path length")
    bad = first[~first["feasible"]]
    if len(bad):
        left.semilogx(bad["N"], np.full(len(bad), feasible["plan_time"].max()), "x", color="tab:red", ms=9,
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
        _plain_log_ticks(ax)
    right.grid(alpha=0.3)
    right.legend(fontsize=9)
    right.set_title("(b) how far above the minimum time T*, every problem (log scale)", fontsize=10)
    fig.suptitle("Fig. 7a: open-loop LP path length against the number of candidate rotations")
    return _save(fig, stem)


def converged_times(results: Results, variants: list[str]) -> pd.DataFrame:
    """Total time to convergence per problem (rows: repetition) and variant (columns); NaN if not converged."""
    runs = results.runs[results.runs["variant"].isin(variants)]
    times = runs.assign(tt=np.where(runs["status"] == "converged", runs["total_time"], np.nan))
    return times.pivot_table(index="repetition", columns="variant", values="tt", dropna=False)[variants]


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
    return _save(fig, stem)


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
            _mean_std(ax, grid, values, style, label=f"{style['label']}: mean $\\pm$ std of {len(keys[v])} "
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
    return _save(fig, stem)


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


DRAW: dict[str, Any] = {
    "fig2": draw_fig2, "fig3": draw_fig3, "fig4": draw_fig4, "fig5": draw_fig5, "fig6ab": draw_fig6ab,
    "fig6cd": draw_fig6cd, "fig7a": draw_fig7a, "fig7b": draw_fig7b, "fig7c": draw_fig7c, "fig7d": draw_fig7d,
}
