"""``swarmctl reproduce``: the paper's figures regenerated from runs, with its claims checked.

The registry :data:`FIGURES` holds one entry per figure panel: its spec under
``experiments/paper/``, how ``--quick`` shrinks it (fewer Monte Carlo runs, a smaller
N grid), the function that draws it (:mod:`swarmctl.paper.figures`) and the function that
measures its claims. :func:`reproduce` runs each spec through the normal runner
(:func:`swarmctl.experiment.sweep.load_plan` + :func:`swarmctl.experiment.campaign.run_plan`, so
``OUT/<figure>/`` is exactly what ``swarmctl run`` writes), draws every figure as PNG
and PDF into ``OUT/figures/``, checks the claims from the Parquet tables and writes
``OUT/report.md`` (and ``OUT/report.json``). :func:`redraw` does the last three steps
on existing results, without running anything (``swarmctl figures OUT``).

Every claim is a row: the figure, the paper's statement (ours are marked), the value
measured, pass or fail, and links to the figure and the recordings. The pass rules do
not depend on ``--quick``; they are written next to each measurement below.
"""

from __future__ import annotations

import contextlib
import json
import math
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from swarmctl.theory import meeting
from swarmctl.paper import figures as F

#: Where the paper's specs live (shipped with the source tree).
SPECS = Path(__file__).resolve().parents[2] / "experiments" / "paper"
DEFAULT_OUT = Path("results") / "paper"


# --- the registry ------------------------------------------------------------------


@dataclass(frozen=True)
class Mode:
    """How one figure runs: overrides (``KEY=VALUE``, as on the command line) and repetitions."""

    overrides: tuple[str, ...] = ()
    repetitions: int | None = None  # None: the spec's own


@dataclass(frozen=True)
class Measurement:
    """What a check found for one claim."""

    measured: str  # in words, with the numbers
    passed: bool
    value: float | None = None  # the headline number (for tests and report.json)


@dataclass(frozen=True)
class FigureDef:
    name: str
    title: str
    spec: Path
    claims: dict[str, str]  # claim id -> the paper's statement ("ours: ..." for additions)
    draw: Callable[[F.Results, Path], list[Path]]
    check: Callable[[F.Results], dict[str, Measurement]]
    full: Mode = Mode()
    quick: Mode = Mode()


@dataclass
class Claim:
    """One row of the report."""

    figure: str
    id: str
    statement: str
    measured: str
    passed: bool
    value: float | None
    figure_png: str  # relative to the report
    recordings: str  # relative to the report

    @property
    def result(self) -> str:
        return "pass" if self.passed else "FAIL"

    def __str__(self) -> str:
        return f"{self.id} ({self.result}): {self.statement} -- measured: {self.measured}"


@dataclass
class Report:
    """What :func:`reproduce` or :func:`redraw` produced; ``path`` is report.md."""

    out_dir: Path
    path: Path
    claims: list[Claim]
    figures: dict[str, list[Path]] = field(default_factory=dict)  # figure -> [png, pdf]
    quick: bool | None = None  # None: unknown (results not written by reproduce)
    wall_seconds: float | None = None  # the whole reproduce (or redraw)
    timings: dict[str, float] = field(default_factory=dict)  # figure -> seconds of its runs
    errors: dict[str, str] = field(default_factory=dict)  # figure -> traceback of a draw or check

    @property
    def failed(self) -> list[Claim]:
        return [c for c in self.claims if not c.passed]

    @property
    def ok(self) -> bool:
        return not self.failed

    def claim(self, claim_id: str) -> Claim:
        for c in self.claims:
            if c.id == claim_id:
                return c
        raise KeyError(f"no claim {claim_id!r} in this report; it has {[c.id for c in self.claims]}")


# --- checks ------------------------------------------------------------------------


def _fmt(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}"


def _monotone(results: F.Results, keys: Iterable[str]) -> tuple[float, int]:
    """Largest step-to-step increase of V relative to V0 over runs, and the number of runs."""
    worst, count = -math.inf, 0
    for key in keys:
        _, v = results.curve(key)
        if len(v) > 1:
            worst = max(worst, float(np.max(np.diff(v)) / v[0]))
        count += 1
    return worst, count


def _monotone_measurement(results: F.Results, keys: list[str]) -> Measurement:
    # Pass: no step raises V by more than 1e-12 V0 (round-off), in any run.
    worst, count = _monotone(results, keys)
    verdict = "V never rises" if worst <= 1e-12 else "V rises"
    return Measurement(f"over {count} runs {verdict}: the largest step-to-step change of V is {worst:+.3g} V0",
                       worst <= 1e-12, worst)


def check_fig2(r: F.Results) -> dict[str, Measurement]:
    run = r.run()
    key = run.run_key
    pos, thrust = r.positions(key, 2), r.thrust(key, 2)
    n = pos.shape[1]
    pairs = meeting.pairwise_meeting_points(pos[0], thrust[0])
    expected = n * (n - 1) // 2
    out = {"fig2.pairs": Measurement(f"{len(pairs)} meeting points for n = {n} agents (n(n-1)/2 = {expected})",
                                     len(pairs) == expected, float(len(pairs)))}
    # Corrected eq. (3) against the direct solve x1 + t R v1 = x2 + t R v2, every pair.
    worst = 0.0
    for i, j, _, _ in pairs:
        phi = np.arctan2(thrust[0, :, 1], thrust[0, :, 0])
        eq3 = meeting.planar_meeting_point(pos[0, i], pos[0, j], phi[i], phi[j])
        direct, _, _ = meeting.planar_fastest_meeting(pos[0, i], pos[0, j], thrust[0, i], thrust[0, j])
        worst = max(worst, float(np.linalg.norm(eq3 - direct) / max(1.0, np.linalg.norm(direct))))
    out["fig2.eq3"] = Measurement(f"largest |eq. 3 - direct solve| over the {len(pairs)} pairs: {_fmt(worst, 2)} "
                                  "(relative)", worst <= 1e-9, worst)
    a, b = r.task(key).spec.goal.agents
    meet = meeting.planar_meeting_point_from_thrust(pos[0, a], pos[0, b], thrust[0, a], thrust[0, b])
    miss = float(max(np.linalg.norm(pos[-1, a] - meet), np.linalg.norm(pos[-1, b] - meet)))
    out["fig2.meet"] = Measurement(
        f"run {run.status} after {int(run.steps)} step(s), t = {_fmt(run.total_time)}; agents {a} and {b} end "
        f"{_fmt(miss, 2)} from their eq. (3) point", run.status == "converged" and miss <= 1e-4, miss)
    return out


def check_fig3(r: F.Results) -> dict[str, Measurement]:
    key = r.run("helix").run_key
    c = r.task(key).spec.controller
    pos, thrust = r.positions(key), r.thrust(key)
    R0 = r.orientation(key, 0)
    v = thrust[0] @ R0  # body thrust: v_i = R0^T (R0 v_i)
    per = (R0 @ np.stack([2 * np.pi * v[:, 0] / c.rate, 0 * v[:, 0], 0 * v[:, 0]])).T  # (n, 3), world frame
    s = c.substeps
    drift = np.stack([pos[k * s] - pos[(k - 1) * s] for k in range(1, c.cycles + 1)])
    err = float(np.abs(drift - per[None]).max())
    out = {"fig3.helix": Measurement(
        f"largest |drift - [2 pi v_x / w, 0, 0]| over {pos.shape[1]} agents x {c.cycles} revolutions: "
        f"{_fmt(err, 2)} (drifts from {_fmt(per[:, 0].min(), 3)} to {_fmt(per[:, 0].max(), 3)} along x)",
        err <= 1e-9, err)}
    key2 = r.run("planar").run_key
    c2 = r.task(key2).spec.controller
    p2, t2 = r.positions(key2, 2), r.thrust(key2, 2)
    s2 = c2.substeps
    ring = p2[:s2]  # s2 points equally spaced in angle on each circle
    centre = ring.mean(axis=0)
    radius = np.linalg.norm(ring - centre[None], axis=-1)
    expected = np.linalg.norm(t2[0], axis=-1) / c2.rate
    radius_err = float(np.abs(radius - expected[None]).max())
    back = float(np.linalg.norm(p2[s2] - p2[0], axis=-1).max())
    out["fig3.circle"] = Measurement(
        f"largest |radius - |v|/w| {_fmt(radius_err, 2)}, largest distance from start after a revolution "
        f"{_fmt(back, 2)} ({p2.shape[1]} agents, w = {c2.rate:g})", radius_err <= 1e-9 and back <= 1e-9,
        max(radius_err, back))
    return out


def check_fig4(r: F.Results) -> dict[str, Measurement]:
    variants = F.fig4_variants(r)
    back = 0.0
    for variant, _, _ in variants:
        p = r.positions(r.run(variant).run_key)
        back = max(back, float(np.linalg.norm(p[-1] - p[0], axis=-1).max()))
    frames = sorted({f for _, _, f in variants})
    out = {"fig4.closed": Measurement(
        f"largest distance of any of the seven agents from its start at the end: {_fmt(back, 2)} "
        f"({len(variants)} runs: w = {', '.join(f'{w:g}' for _, w, f in variants if f == 'body')} about body axes"
        f"{', w = 1 about world axes' if 'world' in frames else ''})", back <= 1e-9, back)}
    rates, devs = [], []
    for variant, w, frame in variants:
        if frame == "body":
            p = r.positions(r.run(variant).run_key)
            rates.append(w)
            devs.append(float(np.linalg.norm(p - p[0], axis=-1).max()))
    slope = float(np.polyfit(np.log(rates), np.log(devs), 1)[0])
    product = np.array(devs) * np.array(rates)
    out["fig4.inverse_w"] = Measurement(
        f"log-log slope of the largest deviation against w: {slope:.6f}; deviation x w = "
        f"{_fmt(product.mean(), 5)} (spread {_fmt(np.ptp(product) / product.mean(), 2)}) at w = "
        f"{', '.join(f'{w:g}' for w in rates)}", abs(slope + 1) <= 1e-6 and len(rates) >= 2, slope)
    return out


def check_fig5(r: F.Results) -> dict[str, Measurement]:
    words_time, words_dist, words_seg = [], [], []
    ok_time = ok_dist = ok_seg = True
    worst_end, worst_spread, max_segments = 0.0, 0.0, 0
    for variant in sorted(r.runs["variant"].unique(), key=lambda v: int(r.run(v).n_agents)):
        run = r.run(variant)
        key = run.run_key
        n = int(run.n_agents)
        dist = F.goal_distances(r, key)
        _, v = r.curve(key)
        end = float(dist[-1].max())
        before = float(v[:-1].min()) if len(v) > 1 else math.nan
        # Pass: at the plan's end every agent is at its goal (1e-6), and before the last
        # segment V was still at least 1e-6 V0 (nobody's plan was complete earlier).
        ok_time &= run.status == "converged" and end <= 1e-6 and before >= 1e-6 * v[0]
        worst_end = max(worst_end, end)
        words_time.append(f"{n} agents: at the end every agent is within {_fmt(end, 2)} of its goal, before the "
                          f"last segment V >= {_fmt(before, 3)} (V0 = {_fmt(v[0], 3)})")
        pos = r.positions(key)
        length = np.linalg.norm(np.diff(pos, axis=0), axis=-1).sum(axis=0)
        speed = np.linalg.norm(r.thrust(key)[0], axis=-1)
        expected = float(run.total_time) * speed
        spread = float(np.abs(length - expected).max() / expected.max())
        worst_spread = max(worst_spread, spread)
        ok_dist &= spread <= 1e-9
        words_dist.append(f"{n} agents: path lengths {', '.join(_fmt(x, 6) for x in length)} "
                          f"(T |v| = {_fmt(expected.max(), 6)})")
        segments = int(run.segments)
        max_segments = max(max_segments, segments)
        ok_seg &= segments <= 3 * n
        words_seg.append(f"{n} agents: N_k = {segments} of N = {r.task(key).spec.controller.rotations}")
    return {
        "fig5.same_time": Measurement("; ".join(words_time), bool(ok_time), worst_end),
        "fig5.same_distance": Measurement("; ".join(words_dist) + f"; largest relative difference "
                                          f"{_fmt(worst_spread, 2)}", bool(ok_dist), worst_spread),
        "fig5.segments": Measurement("; ".join(words_seg), bool(ok_seg), float(max_segments)),
    }


def _first_time_below(t: np.ndarray, v: np.ndarray, level: float) -> float:
    below = np.nonzero(v <= level)[0]
    return float(t[below[0]]) if len(below) else math.inf


def check_fig6ab(r: F.Results) -> dict[str, Measurement]:
    out = {"fig6ab.monotone": _monotone_measurement(r, list(r.runs["run_key"]))}
    exact = r.select("exact")
    shown = r.run("exact")
    converged = int((exact["status"] == "converged").sum())
    tol = float(r.task(shown.run_key).spec.controller.tol)
    out["fig6ab.reach"] = Measurement(
        f"shown run: {shown.status}, V = {_fmt(shown.final_objective, 3)} <= tol {tol:g} after t = "
        f"{_fmt(shown.total_time)}; {converged}/{len(exact)} problems within {r.task(shown.run_key).spec.controller.max_steps} steps",
        shown.status == "converged", float(shown.final_objective))
    # Ours: the exact rotation is at least as good as Nelder-Mead's, step by step. From
    # every state on Nelder-Mead's path, the step of eq. (31) along the exact rotation
    # lowers V at least as much as the step along the rotation Nelder-Mead chose (the
    # world thrust it then held, from the trajectories table). Pass: never less (1e-9).
    from swarmctl.control.feedback import best_rotation

    nm = r.select("nelder_mead")
    ratios, time_ratios = [], []
    for rep in nm["repetition"]:
        k_nm, k_ex = r.run("nelder_mead", rep).run_key, r.run("exact", rep).run_key
        goal = r.problem(k_nm).goal
        pos, thrust = r.positions(k_nm), r.thrust(k_nm)
        body = thrust[0] @ r.orientation(k_nm, 0)
        for k in range(len(pos) - 1):
            x = pos[k]
            v0 = goal.objective(x)
            held = thrust[k + 1]
            best = body @ best_rotation(goal.residual(x), body).T
            drop_nm = v0 - goal.objective(x + goal.optimal_step(x, held) * held)
            drop_ex = v0 - goal.objective(x + goal.optimal_step(x, best) * best)
            if drop_nm > 1e-12 * v0:
                ratios.append(drop_ex / drop_nm)
        # Whole runs, for the record: the actuation time each needs to reach the objective
        # Nelder-Mead ended at (or tol), with 0.1 % slack.
        t_nm, v_nm = r.curve(k_nm)
        t_ex, v_ex = r.curve(k_ex)
        level = max(tol, float(v_nm[-1])) * (1 + 1e-3)
        time_ratios.append(_first_time_below(t_ex, v_ex, level) / max(_first_time_below(t_nm, v_nm, level), 1e-300))
    ratios, time_ratios = np.array(ratios), np.array(time_ratios)
    per_step = lambda frame: float((frame["wall_seconds"] / frame["steps"].clip(lower=1)).mean())
    worst = float(ratios.min()) if len(ratios) else math.nan
    out["fig6ab.exact_vs_nm"] = Measurement(
        f"from each of the {len(ratios)} states on Nelder-Mead's paths ({len(nm)} problems, first "
        f"{_fmt(float(nm['total_time'].max()), 3)} time units) the exact rotation lowers V by {worst:.9f} to "
        f"{_fmt(float(ratios.max()), 4)} x as much as Nelder-Mead's rotation (mean {_fmt(float(ratios.mean()), 6)}); "
        f"over whole runs the two reach the same objective at {_fmt(float(time_ratios.min()), 5)} to "
        f"{_fmt(float(time_ratios.max()), 5)} x the time (greedy is myopic); wall time per step "
        f"{per_step(exact) * 1e3:.3g} ms vs {per_step(nm) * 1e3:.3g} ms",
        bool(len(ratios)) and worst >= 1 - 1e-9, worst)
    return out


def check_fig6cd(r: F.Results) -> dict[str, Measurement]:
    out = {"fig6cd.monotone": _monotone_measurement(r, list(r.runs["run_key"]))}
    runs = r.select()
    done = runs[runs["status"] == "converged"]
    misses = [float(np.linalg.norm(r.positions(k)[-1] - F.meeting_point(r, k)[None], axis=-1).max())
              for k in done["run_key"]]
    shown = r.run()
    worst = max(misses) if misses else math.inf
    # Pass: the shown run converged, and every converged run ends within 1e-3 of eq. (26)'s point.
    out["fig6cd.eq26"] = Measurement(
        f"{len(done)}/{len(runs)} problems converged (V <= {r.task(shown.run_key).spec.controller.tol:g}); "
        f"their agents end at most {_fmt(worst, 2)} from eq. (26)'s point (shown run: "
        f"{_fmt(misses[0], 2) if shown.status == 'converged' else shown.status})",
        shown.status == "converged" and worst <= 1e-3, worst)
    return out


def check_fig7a(r: F.Results) -> dict[str, Measurement]:
    lp = F.lp_table(r)
    ok = lp[lp["feasible"]]
    ratio = lp.pivot_table(index="repetition", columns="N", values="time_ratio")
    complete = ratio.dropna()
    means = complete.mean(axis=0)
    grid = list(means.index)
    infeasible = lp[~lp["feasible"]].groupby("N").size().to_dict()
    # Pass: over the problems feasible at every N, the mean of LP(N)/T* never rises with N
    # and ends lower than it starts.
    steps = np.diff(means.to_numpy())
    per_problem = int((np.diff(complete.to_numpy(), axis=1) <= 1e-9).all(axis=1).sum())
    decreasing = len(complete) > 0 and bool((steps <= 1e-9).all()) and means.iloc[-1] < means.iloc[0]
    out = {"fig7a.decreasing": Measurement(
        f"mean LP(N)/T* over {len(complete)} problems feasible at every N: "
        + ", ".join(f"N={n}: {m:.4f}" for n, m in means.items())
        + f"; non-increasing on {per_problem}/{len(complete)} problems"
        + (f"; infeasible LPs: {', '.join(f'N={n}: {c}' for n, c in infeasible.items())}" if infeasible else ""),
        decreasing, float(steps.max()) if len(steps) else None)}
    large = [n for n in grid if n >= 200]
    # Pass: from N = 200 to the largest N the mean changes by less than 5 %.
    change = float((means[200] - means[large[-1]]) / means[200]) if 200 in means and large else math.nan
    out["fig7a.flat"] = Measurement(
        f"mean LP(N)/T* from N = 200 to N = {large[-1] if large else '?'}: {_fmt(means.get(200, math.nan), 4)} -> "
        f"{_fmt(means[large[-1]], 4) if large else '?'}, a change of {_fmt(100 * change, 3)} %",
        bool(change < 0.05), change)
    lowest = float(ok["time_ratio"].min())
    opt = r.runs[r.runs["controller"] == "optimal"]
    opt_words = ""
    if len(opt):
        opt_words = (f"; the optimal planner realizes T* on {int((opt['status'] == 'converged').sum())}/{len(opt)} "
                     f"problems (plan time / T* = {_fmt(float(opt['time_ratio'].max()), 6)})")
    # Pass: no LP plan is shorter than T* (1e-6 relative slack for the solver's tolerance).
    out["fig7a.above_tstar"] = Measurement(
        f"smallest LP(N)/T* over {len(ok)} feasible LP runs: {_fmt(lowest, 7)}" + opt_words,
        lowest >= 1 - 1e-6, lowest)
    at200 = lp[lp["N"] == 200]
    r200 = at200["time_ratio"].dropna()
    # Pass: LP(200) is feasible on every problem and >= T* (a reported number).
    out["fig7a.lp200"] = Measurement(
        f"LP(200)/T* = {_fmt(r200.mean(), 4)} +- {_fmt(r200.std(ddof=0), 2)} (mean +- std, min {_fmt(r200.min(), 4)},"
        f" max {_fmt(r200.max(), 4)}) over {len(r200)}/{len(at200)} problems",
        len(r200) == len(at200) > 0 and bool(r200.min() >= 1 - 1e-6), float(r200.mean()) if len(r200) else None)
    return out


def check_fig7b(r: F.Results) -> dict[str, Measurement]:
    times = F.converged_times(r, ["random", "lp_select", "greedy"])
    both = times.dropna()
    counts = {m: int(times[m].notna().sum()) for m in times.columns}
    lp_ratio = float(both["lp_select"].mean() / both["greedy"].mean()) if len(both) else math.nan
    random_ratio = float(both["random"].mean() / both["greedy"].mean()) if len(both) else math.nan
    per = (both["random"] / both["greedy"]) if len(both) else both["random"]
    basis = (f"mean time to converge over the {len(both)} of {len(times)} problems where all three converge "
             f"(converged: random {counts['random']}, LP-selected {counts['lp_select']}, greedy {counts['greedy']})")
    # Pass: "competitive" = LP-selected's mean time within [2/3, 3/2] of greedy's;
    # "about twice" = random's mean time within [1.5, 2.5] x greedy's.
    return {
        "fig7b.competitive": Measurement(
            f"LP-selected / greedy = {_fmt(lp_ratio, 3)} ({_fmt(both['lp_select'].mean(), 4)} vs "
            f"{_fmt(both['greedy'].mean(), 4)} time units); {basis}", 2 / 3 <= lp_ratio <= 1.5, lp_ratio),
        "fig7b.random_twice": Measurement(
            f"random / greedy = {_fmt(random_ratio, 3)} ({_fmt(both['random'].mean(), 4)} vs "
            f"{_fmt(both['greedy'].mean(), 4)}; per-problem median {_fmt(float(np.median(per)), 3)}); {basis}",
            1.5 <= random_ratio <= 2.5, random_ratio),
    }


def check_fig7c(r: F.Results) -> dict[str, Measurement]:
    clean, noisy = r.select("noiseless"), r.select("noisy")
    t0 = clean[clean["status"] == "converged"]["total_time"]
    tn = noisy[noisy["status"] == "converged"]["total_time"]
    fraction = len(tn) / len(noisy) if len(noisy) else 0.0
    sigma = r.task(noisy["run_key"].iloc[0]).spec.noise.position_sigma
    slowdown = float(tn.mean() / t0.mean()) if len(tn) and len(t0) else math.nan
    # Pass: every noisy run converges, and on average later than the noiseless run.
    return {"fig7c.noise": Measurement(
        f"without noise: {len(t0)}/{len(clean)} converge, mean time {_fmt(t0.mean(), 4)}; with noise sigma = "
        f"{sigma:g}: {len(tn)}/{len(noisy)} converge, mean time {_fmt(tn.mean(), 4)} +- {_fmt(tn.std(ddof=0), 3)} "
        f"(x {_fmt(slowdown, 3)})", fraction == 1.0 and len(t0) == len(clean) and slowdown > 1, slowdown)}


def check_fig7d(r: F.Results) -> dict[str, Measurement]:
    from swarmctl.theory.reachability import objective_floor

    plain, pert = r.select("unperturbed"), r.select("perturbed")
    tol = float(r.task(plain["run_key"].iloc[0]).spec.controller.tol)
    stalled = plain[(plain["status"] == "stalled") & (plain["final_objective"] > tol)]
    problem = r.problem(plain["run_key"].iloc[0])
    floor, _ = objective_floor(problem.state, problem.goal)
    v_end = float(plain["final_objective"].mean())
    done = pert[pert["status"] == "converged"]
    fraction = len(done) / len(pert) if len(pert) else 0.0
    return {
        # Pass: every unperturbed run stalls above tol.
        "fig7d.stall": Measurement(
            f"{len(stalled)}/{len(plain)} unperturbed runs stall, at V = {_fmt(v_end, 5)} (tol {tol:g}) after "
            f"t = {_fmt(float(plain['total_time'].mean()), 4)}; the least V any command sequence reaches from this "
            f"start is {_fmt(floor, 5)}", len(stalled) == len(plain) > 0, v_end),
        # Pass: every perturbed run converges.
        "fig7d.converge": Measurement(
            f"{len(done)}/{len(pert)} perturbed runs converge (fraction {_fmt(fraction, 3)}), mean time "
            f"{_fmt(done['total_time'].mean(), 4)} +- {_fmt(done['total_time'].std(ddof=0), 3)}",
            fraction == 1.0, fraction),
    }


def _variants(variants: dict) -> str:
    """A ``variants=...`` override (JSON is YAML flow syntax)."""
    return "variants=" + json.dumps(variants, separators=(", ", ": "))


_QUICK_FIG7A = {f"lp_{n}": {"controller": {"rotations": n}} for n in (10, 20, 50, 100, 200, 500)}
_QUICK_FIG7A["optimal"] = {"controller": {"kind": "optimal"}}


def _fig(name, title, claims, full=Mode(), quick=Mode()) -> FigureDef:
    return FigureDef(name, title, SPECS / f"{name}.yaml", claims, F.DRAW[name], globals()[f"check_{name}"],
                     full, quick)


FIGURES: dict[str, FigureDef] = {f.name: f for f in [
    _fig("fig2", "planar pairwise meeting points; two agents brought together", {
        "fig2.pairs": "n > 2 agents in the plane have n(n-1)/2 potential meeting locations (Fig. 2)",
        "fig2.eq3": "ours: the corrected eq. (3) gives the same point as solving x1 + t R v1 = x2 + t R v2 directly",
        "fig2.meet": "two agents can meet at only one unique location (eq. 3); a shared control brings agents "
                     "1 and 5 together (Fig. 2 right; 0-based agents 0 and 4)",
    }),
    _fig("fig3", "helix under single-axis revolution", {
        "fig3.helix": "after one revolution about local x each agent has been displaced by [2 pi v_x, 0, 0] "
                      "(at 1 rad/s)",
        "fig3.circle": "in 2D, revolving about the local z-axis gives circular orbits of radius r = |v|/w",
    }),
    _fig("fig4", "closed orbits of seven agents under eq. (7)", {
        "fig4.closed": "eight revolutions (eq. 7) return all self-propelled agents to their initial positions",
        "fig4.inverse_w": "the maximum deviation scales linearly with the inverse of the angular velocity",
    }),
    _fig("fig5", "open-loop LP, two and three agents", {
        "fig5.same_time": "all spheres reach the goal location at the same time",
        "fig5.same_distance": "all spheres move the same total distance",
        "fig5.segments": "LP selects N_k << N rotations, usually N_k = 9 (N = 200)",
    }),
    _fig("fig6ab", "greedy feedback, three agents to goals", {
        "fig6ab.monotone": "the objective decreases monotonically along the trajectory (section III-E)",
        "fig6ab.reach": "three agents reach arbitrary goal locations simultaneously (Fig. 6a)",
        "fig6ab.exact_vs_nm": "ours: the exact greedy rotation (Wahba) does the same or better than the "
                              "reference Nelder-Mead search",
    }, full=Mode(repetitions=10), quick=Mode(repetitions=3)),
    _fig("fig6cd", "four agents meet at their mean", {
        "fig6cd.monotone": "the objective (spread) decreases monotonically (Fig. 6d)",
        "fig6cd.eq26": "four agents meet at the unique position of eq. (26)",
    }, full=Mode(repetitions=20), quick=Mode(repetitions=5)),
    _fig("fig7a", "LP total path length vs N, with T*", {
        "fig7a.decreasing": "path lengths decrease monotonically with the number of rotation matrices N",
        "fig7a.flat": "the total path length has little change when N >= 200 (here: < 5 % to the largest N)",
        "fig7a.above_tstar": "ours: no LP plan is shorter than the minimum time T* = s1 + s2 - sign(det S) s3",
        "fig7a.lp200": "ours: LP(200) / T*, how far the paper's N = 200 is from the optimum",
    }, full=Mode(repetitions=20), quick=Mode((_variants(_QUICK_FIG7A),), repetitions=5)),
    _fig("fig7b", "random vs LP-selected vs greedy feedback", {
        "fig7b.competitive": "methods (ii) LP-selected and (iii) greedy have competitive performance "
                             "(here: mean time within a factor 1.5)",
        "fig7b.random_twice": "method (i) random takes about twice as long to converge (here: 1.5 to 2.5 x greedy)",
    }, full=Mode(repetitions=30), quick=Mode(repetitions=4)),
    _fig("fig7c", "greedy with and without position noise", {
        "fig7c.noise": "position noise slows greedy control down but does not prevent convergence "
                       "(50 runs, mean and std)",
    }, full=Mode(repetitions=50), quick=Mode(repetitions=10)),
    _fig("fig7d", "ten agents with and without thrust perturbations", {
        "fig7d.stall": "without perturbations greedy control gets trapped in a local minimum",
        "fig7d.converge": "with thrust perturbations the shared control brings n > 4 agents (ten) to the origin: "
                          "all runs converge (50 runs, mean and std)",
    }, full=Mode(repetitions=50), quick=Mode(repetitions=10)),
]}

#: Every claim id, in report order.
CLAIMS: list[str] = [claim for f in FIGURES.values() for claim in f.claims]


def figure_names(names: Sequence[str] | None) -> list[str]:
    """The figures to work on, in registry order; ValueError naming unknown ones."""
    if not names:
        return list(FIGURES)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise ValueError(f"unknown figure{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}; "
                         f"expected one of: {', '.join(FIGURES)}")
    return [n for n in FIGURES if n in set(names)]


# --- drawing and checking one figure -------------------------------------------------


def evaluate(name: str, out_dir: str | Path) -> dict:
    """Draw one figure and check its claims from ``out_dir/name``; plain data (runs in a worker).

    Never raises: a figure that cannot be drawn or checked fails all of its claims, with
    the reason.
    """
    fig = FIGURES[name]
    out_dir = Path(out_dir)
    result = {"name": name, "paths": [], "measurements": {}, "error": None, "failed_runs": []}
    try:
        results = F.Results.load(out_dir / name)
    except Exception as exc:  # noqa: BLE001 - reported in the report, not raised
        result["error"] = f"{type(exc).__name__}: {exc}"
        return result
    failed = results.runs[results.runs["status"] == "failed"]
    result["failed_runs"] = failed[["run_key", "message"]].to_dict("records")
    errors = []
    try:
        result["paths"] = [str(p) for p in fig.draw(results, out_dir / "figures" / name)]
    except Exception:  # noqa: BLE001
        errors.append("drawing:\n" + traceback.format_exc())
    try:
        measurements = fig.check(results)
        result["measurements"] = {k: asdict(m) for k, m in measurements.items()}
    except Exception:  # noqa: BLE001
        errors.append("checking:\n" + traceback.format_exc())
    result["error"] = "\n".join(errors) or None
    return result


def _claims(name: str, evaluated: dict, out_dir: Path) -> list[Claim]:
    fig = FIGURES[name]
    png = f"figures/{name}.png"
    recordings = f"{name}/recordings/" if (out_dir / name / "recordings").is_dir() else f"{name}/"
    rows = []
    for claim_id, statement in fig.claims.items():
        m = evaluated["measurements"].get(claim_id)
        if m is None:
            error = (evaluated["error"] or "no measurement").strip().splitlines()[-1]
            rows.append(Claim(name, claim_id, statement, f"not measured: {error}", False, None, png, recordings))
        else:
            value = m["value"]
            value = float(value) if value is not None and np.isfinite(value) else value
            rows.append(Claim(name, claim_id, statement, m["measured"], bool(m["passed"]), value, png, recordings))
    failures = evaluated.get("failed_runs") or []
    if failures:
        rows.append(Claim(name, f"{name}.runs", "every run of the spec completes", f"{len(failures)} run(s) failed: "
                          + "; ".join(f"{f['run_key']}: {f['message']}" for f in failures[:3]), False,
                          float(len(failures)), png, recordings))
    return rows


# --- the report ------------------------------------------------------------------------


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def write_report(report: Report) -> Path:
    mode = {True: "quick (`--quick`)", False: "full", None: "unknown"}[report.quick]
    lines = [
        "# swarmctl reproduce: the paper's figures and claims",
        "",
        f"Huang, Leclerc and Becker (2019), regenerated by swarmctl from the runs in this directory. Mode: {mode}. "
        f"Written {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}"
        + (f", wall time {report.wall_seconds:.1f} s." if report.wall_seconds is not None else "."),
        "",
        f"**{len(report.claims) - len(report.failed)} of {len(report.claims)} claims pass"
        + (f"; failed: {', '.join(c.id for c in report.failed)}" if report.failed else "") + ".**",
        "",
        "| figure | claim (paper) | measured | result | figure | recordings |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for c in report.claims:
        lines.append(f"| {c.figure} | {_cell(c.statement)} | {_cell(c.measured)} | "
                     f"{'pass' if c.passed else '**FAIL**'} | [png]({c.figure_png}) | [{c.recordings}]({c.recordings}) |")
    lines += ["", ("Recordings open with `rerun FILE.rrd`; each figure's results directory holds the Parquet datasets "
              "`runs/`, `steps/`, `trajectories/` and `manifest.json`, as `swarmctl run` writes them."), ""]
    if report.timings:
        lines += ["| figure | runs (s) |", "| --- | --- |"]
        lines += [f"| {name} | {seconds:.1f} |" for name, seconds in report.timings.items()]
        lines.append("")
    for name, paths in report.figures.items():
        png = [p for p in paths if p.suffix == ".png"]
        if png:
            lines += [f"## {name}: {FIGURES[name].title}", "", (f"![{name}](figures/{png[0].name}) "
                      f"([pdf](figures/{png[0].with_suffix('.pdf').name}))"), ""]
    for name, error in report.errors.items():
        lines += [f"## {name}: error", "", "```", error.strip(), "```", ""]
    report.path.parent.mkdir(parents=True, exist_ok=True)
    report.path.write_text("\n".join(lines))
    (report.out_dir / "report.json").write_text(json.dumps({
        "quick": report.quick, "wall_seconds": report.wall_seconds, "timings": report.timings,
        "claims": [asdict(c) for c in report.claims], "failed": [c.id for c in report.failed],
    }, indent=1, default=str) + "\n")
    return report.path


def _assemble(out_dir: Path, names: list[str], evaluated: dict[str, dict], quick: bool | None, wall: float,
              timings: dict[str, float]) -> Report:
    claims, paths, errors = [], {}, {}
    for name in names:
        ev = evaluated[name]
        claims += _claims(name, ev, out_dir)
        paths[name] = [Path(p) for p in ev["paths"]]
        if ev["error"]:
            errors[name] = ev["error"]
    report = Report(out_dir, out_dir / "report.md", claims, paths, quick, wall, timings, errors)
    write_report(report)
    return report


# --- the two entry points ------------------------------------------------------------------


def reproduce(names: Sequence[str] | None = None, quick: bool = False, out_dir: str | Path = DEFAULT_OUT,
              jobs: int = 1, progress: Callable[[str], None] | None = None) -> Report:
    """Run the figures' specs, draw the figures, check the claims, write ``out_dir/report.md``.

    ``names``: figure names (``fig2`` ... ``fig7d``, see :data:`FIGURES`); None or empty for
    all; an unknown name raises ValueError listing the valid ones. ``quick``: fewer Monte
    Carlo runs and a smaller N grid (for CI). ``jobs``: local worker processes (1: in this
    process). Each figure's runs go to ``out_dir/<figure>/`` exactly as ``swarmctl run``
    writes them (runs already done there are reused; results of a different spec, e.g. of
    the other mode, are replaced). ``progress(line)`` is called with one line per event.
    """
    from swarmctl.experiment.campaign import run_plan
    from swarmctl.experiment.executors import make_executor
    from swarmctl.io.manifest import environment
    from swarmctl.experiment.sweep import load_plan

    selected = figure_names(names)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda line: None)
    plans = {}
    for name in selected:  # validate everything before running anything
        fig = FIGURES[name]
        mode = fig.quick if quick else fig.full
        plans[name] = (load_plan(fig.spec, list(mode.overrides), mode.repetitions), mode)
    start = time.perf_counter()
    timings: dict[str, float] = {}
    evaluated: dict[str, dict] = {}
    lock = threading.Lock()
    executor_name = f"processes:{jobs}" if jobs > 1 else "inline"

    def one(name: str, executor: Executor) -> None:
        plan, mode = plans[name]
        overrides = list(mode.overrides) + ([f"--repetitions {mode.repetitions}"] if mode.repetitions else [])
        base = environment(source=str(FIGURES[name].spec), overrides=overrides, executor=executor_name)
        t0 = time.perf_counter()
        summary = run_plan(plan, out_dir / name, executor, manifest=base, force=True)
        seconds = time.perf_counter() - t0
        say(f"{name}: {len(summary.executed)} runs in {seconds:.1f} s ({summary.skipped} already done)"
            + (f", {len(summary.failed)} failed" if summary.failed else ""))
        ev = executor.submit(evaluate, name, str(out_dir)).result()
        passed = sum(bool(m["passed"]) for m in ev["measurements"].values())
        say(f"{name}: drawn and checked, {passed}/{len(FIGURES[name].claims)} claims pass"
            + (" (errors, see the report)" if ev["error"] else ""))
        with lock:
            timings[name] = seconds
            evaluated[name] = ev

    with make_executor(jobs) as (executor, _):
        if jobs > 1:  # every figure at once: the pool's workers are never idle waiting for one figure
            with ThreadPoolExecutor(max_workers=len(selected)) as threads:
                for future in [threads.submit(one, name, executor) for name in selected]:
                    future.result()
        else:
            for name in selected:
                one(name, executor)
    wall = time.perf_counter() - start
    report = _assemble(out_dir, selected, evaluated, quick, wall, {n: timings[n] for n in selected})
    with contextlib.suppress(OSError):
        (out_dir / "reproduce.json").write_text(json.dumps({"quick": quick, "figures": selected,
                                                            "wall_seconds": wall, "jobs": jobs}, indent=1) + "\n")
    say(f"report: {report.path} ({len(report.claims) - len(report.failed)}/{len(report.claims)} claims pass)")
    return report


def redraw(out_dir: str | Path = DEFAULT_OUT, names: Sequence[str] | None = None) -> Report:
    """Redraw the figures and recheck the claims from the results already in ``out_dir``.

    Nothing runs. ``out_dir`` is a directory written by :func:`reproduce` (one results
    directory per figure); figures without results there are left out, or, when
    ``names`` asks for them, fail their claims. ValueError when it holds none.
    """
    out_dir = Path(out_dir)
    requested = figure_names(names)
    present = [n for n in requested if (out_dir / n / "manifest.json").is_file()]
    if not present:
        raise ValueError(f"{out_dir}: expected the results of `swarmctl reproduce` (subdirectories "
                         f"{', '.join(FIGURES)} with manifest.json), found none")
    selected = requested if names else present
    start = time.perf_counter()
    evaluated = {name: evaluate(name, out_dir) for name in selected}
    quick = None
    with contextlib.suppress(OSError, ValueError):
        quick = json.loads((out_dir / "reproduce.json").read_text()).get("quick")
    return _assemble(out_dir, selected, evaluated, quick, time.perf_counter() - start, {})
