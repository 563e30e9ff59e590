"""Minimum-time planning three ways, measured side by side in one process.

* closed form: ``T* = s1 + s2 - sign(det S) s3`` and the tetrahedron plan, through
  ``swarmctl.theory.planner.solve`` (goal map, rank check, one 3x3 SVD); "formula" is the 3x3
  algebra alone;
* SDP: the same problem as ``minimize tr Y`` over PSD 4x4 Y (cvxpy + Clarabel, the
  problem built once and reused, as the planner does);
* LP(200): the paper's LP (eq. 27) over 200 Euler-XYX candidates (cvxpy + Clarabel,
  built once), the candidates drawn per problem.

Prints the planning wall time per problem of each (median over problems and rounds,
interleaved so that machine noise hits all alike; the simulator's verification of the
plan is not timed) and its ratio to the closed form, then the LP's total actuation time
over T* on the same problems: LP(200) / T* (median and worst) and, with ``--sweep``, the
median and worst for every N of Fig. 7a. The problems are the 20 seeded three-agent
problems of ``tests/test_optimal.py``. Run: ``.venv/bin/python benchmarks/bench_optimal.py [--sweep]``.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from scipy.spatial.transform import Rotation

from swarmctl import theory
from swarmctl.core import sampling
from swarmctl.core.goals import Goal
from swarmctl.core.rotation_sampling import sample_rotations
from swarmctl.core.swarm import SwarmState
from swarmctl.theory.lp import TimeLP

NS = (20, 50, 100, 200, 500, 1000, 5000)


def problem(seed: int, n: int = 3):
    """The same problems as tests/test_optimal.py: reference draws, thrusts alternating
    positive octant (odd seeds) and sphere (even seeds)."""
    thrust = "positive-octant" if seed % 2 else "sphere"
    rng = np.random.default_rng(1000 + seed)
    V = sampling.VECTOR_SAMPLERS[thrust](rng, n, 3)
    x0 = 5.0 * rng.standard_normal((n, 3))
    goal = Goal.points(2.0 * rng.standard_normal((n, 3)))
    return SwarmState.create(x0, V, Rotation.random(rng=rng).as_matrix()), goal


def main(count: int = 20, rounds: int = 5, sweep: bool = False) -> None:
    problems = [problem(seed) for seed in range(count)]
    sdp = theory.TimeSDP("CLARABEL")
    lp = TimeLP(9, 200)

    def closed_form(state, goal, seed):
        return theory.solve(state, goal, verify=False)

    def formula(state, goal, seed):  # the 3x3 algebra alone: S = (Xhat - X) V^-1, special SVD, tetrahedron
        S = (goal.d.reshape(-1, 3) - state.positions).T @ np.linalg.inv(state.thrust.T)
        return theory.tetrahedron_plan(S)

    def semidefinite(state, goal, seed):
        return theory.solve(state, goal, solver=sdp, method="sdp", verify=False)

    def lp200(state, goal, seed):
        R = sample_rotations("euler-xyx", 200, np.random.default_rng(seed))
        return lp.solve_goal(goal, state.positions, state.thrust, R)

    planners = {"closed form": closed_form, "  formula": formula, "SDP": semidefinite, "LP(200)": lp200}
    for planner in planners.values():  # warm up imports and cvxpy's compilation
        planner(*problems[0], 0)
    seconds = {name: [] for name in planners}
    for _ in range(rounds):
        for seed, (state, goal) in enumerate(problems):
            for name, planner in planners.items():
                started = time.perf_counter()
                planner(state, goal, seed)
                seconds[name].append(time.perf_counter() - started)
    base = np.median(seconds["closed form"])
    print(f"planning time per problem ({count} problems x {rounds} rounds, median; ratio to the closed form)")
    for name, values in seconds.items():
        print(f"  {name:12s} {1e3 * np.median(values):9.3f} ms   x{np.median(values) / base:8.1f}")

    T_star = np.array([closed_form(state, goal, seed).optimal_time for seed, (state, goal) in enumerate(problems)])
    sdp_time = np.array([semidefinite(state, goal, seed).optimal_time for seed, (state, goal) in enumerate(problems)])
    print(f"SDP optimum vs closed form: largest relative difference {np.max(np.abs(sdp_time / T_star - 1)):.2e}")
    ratios = np.array([lp200(state, goal, seed).total_time for seed, (state, goal) in enumerate(problems)]) / T_star
    print(f"LP(200) / T* over the {count} problems: median {np.median(ratios):.4f}, worst {np.max(ratios):.4f}, "
          f"best {np.min(ratios):.4f}")
    if sweep:
        print("LP(N) / T* (Fig. 7a and its limit): N, median, worst, infeasible LPs")
        lps = {N: TimeLP(9, N) for N in NS}
        for N in NS:
            values, infeasible = [], 0
            for seed, (state, goal) in enumerate(problems):
                R = sample_rotations("euler-xyx", N, np.random.default_rng(seed))
                solution = lps[N].solve_goal(goal, state.positions, state.thrust, R)
                if solution.ok:
                    values.append(solution.total_time / T_star[seed])
                else:
                    infeasible += 1
            print(f"  {N:5d}  {np.median(values):.5f}  {np.max(values):.5f}  {infeasible}")


if __name__ == "__main__":
    main(sweep="--sweep" in sys.argv[1:])
