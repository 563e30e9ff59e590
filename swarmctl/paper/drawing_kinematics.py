"""Figs. 2-4: what one shared rotation does to every agent (paper sections II and III-B).

Fig. 2: planar meeting points (eq. 3); Fig. 3: circles and helices under one revolution
about a local axis; Fig. 4: the closed orbits of eq. (7).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from swarmctl.paper.drawing import (
    LEN,
    agent_color,
    agent_handles,
    equal_3d,
    label_3d,
    marker_handles,
    paths_3d,
    plain_log_ticks,
    save,
)
from swarmctl.paper.results import Results, fig4_variants
from swarmctl.theory import meeting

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
    left.legend(handles=agent_handles(n) + [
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
    right.legend(handles=agent_handles(n) + [
        Line2D([], [], ls="", marker="*", color="white", markeredgecolor="black", markersize=15,
               label=f"meeting point of {a},{b} (eq. 3)"),
        Line2D([], [], color="0.3", lw=2.2, label=f"agents {a}, {b}: goal 'meet'"),
        Line2D([], [], color="0.3", lw=1.4, ls=":", label="the others: free"),
        Line2D([], [], ls="", marker="o", color="0.3", markersize=5, label="end")],
        loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.suptitle("Fig. 2: planar agents under one shared rotation (eq. 1)")
    return save(fig, stem)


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
    top.legend(handles=agent_handles(p2.shape[1]) + marker_handles(goal=False, extra=[
        Line2D([], [], color="black", marker=r"$\rightarrow$", ls="", markersize=12, label="initial thrust")]),
        fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax = bottom_fig.add_subplot(projection="3d")
    paths_3d(ax, p3, lw=1.3)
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
    label_3d(ax)
    ax.view_init(elev=18, azim=-72)
    ax.set_title(f"(bottom) space, {cycles} revolutions about local x at w = {rate:g}: helices drifting by "
                 r"$[2\pi v_x/w, 0, 0]$ per revolution (x axis compressed)", fontsize=10)
    ax.legend(handles=agent_handles(p3.shape[1]) + marker_handles(goal=False, extra=[
        Line2D([], [], color="black", lw=1, label="initial thrust")]), fontsize=8, loc="upper left",
        bbox_to_anchor=(0.0, 0.95))
    fig.suptitle("Fig. 3: revolving about one local axis")
    return save(fig, stem)


# --- Fig. 4 --------------------------------------------------------------------------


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
    paths_3d(ax, pos, ends=False, lw=1.4)
    for k in range(substeps, len(pos), substeps):  # after each half revolution: t = k pi / w
        for i in range(pos.shape[1]):
            ax.scatter(*pos[k, i], color=agent_color(i), s=10, depthshade=False)
            ax.quiver(*pos[k, i], *thrust[k, i], color="black", lw=0.8, arrow_length_ratio=0.3)
    equal_3d(ax, pos.reshape(-1, 3))
    label_3d(ax)
    ax.view_init(elev=25, azim=-50)
    ax.set_title(f"(a) eq. (7) at w = {base_rate:g}: agents and thrust redrawn at t = k$\\pi$/w", fontsize=10)
    ax.legend(handles=agent_handles(pos.shape[1]) + marker_handles(goal=False, extra=[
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
    plain_log_ticks(right, minor_y=True)
    right.set_xlabel("revolution rate w (rad per time unit)")
    right.set_ylabel(f"largest deviation from start {LEN}")
    right.grid(alpha=0.3, which="both")
    right.legend(fontsize=9)
    right.set_title("(b) the deviation scales as 1/w; every agent returns to its start", fontsize=10)
    fig.suptitle("Fig. 4: closed orbits of seven agents under eq. (7)")
    return save(fig, stem)

