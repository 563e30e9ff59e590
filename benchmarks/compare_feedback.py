"""Paper Fig. 7b in numbers: actuation time of random and LP-selected rotations relative to greedy.

Ten problems in the reference setting (three agents, positions randn*5, goals randn*2,
positive-octant thrust), the first ten seeds whose thrust matrix is well conditioned
(cond < 10; on nearly parallel thrusts every method crawls). Each method runs on the
same problems to V <= 1e-4; the script prints per-problem and pooled time ratios, and
the wall time per step of each method, measured side by side in one process.
Run: ``.venv/bin/python benchmarks/compare_feedback.py``.
"""

from __future__ import annotations

import time

import numpy as np

from swarmctl.control.feedback import Greedy, RandomRotation
from swarmctl.control.lp_select import LPSelect
from swarmctl.core.goals import Goal
from swarmctl.core.swarm import SwarmState
from swarmctl.sim.loop import simulate
from swarmctl.sim.stop import StopRule


def problem(seed: int):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(3, 3)) * 5
    v = rng.random((3, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return SwarmState.create(x, v), Goal.points(rng.normal(size=(3, 3)) * 2)


def main(count: int = 10) -> None:
    seeds = [s for s in range(500) if np.linalg.cond(problem(s)[0].thrust) < 10][:count]
    methods = {
        "greedy (exact)": lambda: Greedy.of(solver="exact"),
        "greedy (nelder-mead)": lambda: Greedy.of(solver="nelder-mead", mode=3),
        "random (haar)": lambda: RandomRotation.of(sampler="haar"),
        "lp_select": lambda: LPSelect(),
    }
    stop = StopRule(tol=1e-4, max_steps=20000, stall_steps=200)
    times = {name: [] for name in methods}
    steps = {name: 0 for name in methods}
    wall = {name: 0.0 for name in methods}
    for seed in seeds:
        state, goal = problem(seed)
        for name, make in methods.items():
            start = time.perf_counter()
            result = simulate(state, goal, make(), stop, np.random.default_rng(seed))
            wall[name] += time.perf_counter() - start
            steps[name] += result.steps
            times[name].append(result.total_time if result.status == "converged" else np.nan)
    base = np.array(times["greedy (exact)"])
    print(f"{len(seeds)} problems (seeds {seeds}); actuation time to V <= 1e-4 relative to exact greedy")
    print(f"{'method':<22} {'pooled':>7} {'median':>7} {'min':>6} {'max':>6} {'converged':>10} {'us/step':>9}")
    for name in methods:
        t = np.array(times[name])
        ratio = t / base
        print(f"{name:<22} {np.nansum(t) / np.nansum(base[~np.isnan(t)]):7.2f} {np.nanmedian(ratio):7.2f} "
              f"{np.nanmin(ratio):6.2f} {np.nanmax(ratio):6.2f} {np.sum(~np.isnan(t)):>7}/{len(t)} "
              f"{wall[name] / steps[name] * 1e6:9.1f}")


if __name__ == "__main__":
    main()
