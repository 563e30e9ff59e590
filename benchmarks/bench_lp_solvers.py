"""One solve of the LP-selected feedback's small LP, the ways we measured, side by side in one process.

The LP is ``minimize sum t  s.t.  M t = b, t >= 0`` with M = C R_v of three agents (9 rows)
over a chain of ``columns`` candidates (51: the re-solves of ``lp_select``; 201: its first
solve). Problems are seeded (reference setting: starts randn*5, goals randn*2, sphere
thrusts); each problem is solved by every option in turn, so load on the machine hits them
alike. Prints the median and mean time per solve, and the largest relative difference of
the optimal total time from swarmctl's cvxpy + Clarabel LP (solver tolerance).
Run: ``.venv/bin/python benchmarks/bench_lp_solvers.py [columns] [problems]``.
"""

from __future__ import annotations

import sys
import time
import warnings

import cvxpy as cp
import highspy
import numpy as np
from scipy.optimize import linprog

from swarmctl.core import sampling
from swarmctl.core.goals import Goal
from swarmctl.core.rotation_sampling import sample_rotations
from swarmctl.theory.lp import TimeLP
from swarmctl.theory.reachability import goal_map

ROWS = 9


def problems(columns: int, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(0)
    out = []
    for _ in range(count):
        V = sampling.sphere(rng, 3, 3)
        x0, goal = 5.0 * rng.standard_normal((3, 3)), Goal.points(2.0 * rng.standard_normal((3, 3)))
        R = sample_rotations("chain", columns, rng)
        out.append((goal_map(goal, V) @ R.reshape(columns, 9).T, goal.error(x0)))
    return out


def _value(value) -> float:
    return np.nan if value is None else float(value)


def cvxpy_solve(columns: int, solver: str):
    M, b = cp.Parameter((ROWS, columns)), cp.Parameter(ROWS)
    t = cp.Variable(columns, nonneg=True)
    problem = cp.Problem(cp.Minimize(cp.sum(t)), [M @ t == b])

    def solve(M_value, b_value):
        M.value, b.value = M_value, b_value
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            problem.solve(solver=solver)
        return np.nan if problem.value is None else problem.value

    return solve


def highs_alone(columns: int):
    """HiGHS' passModel + run and nothing else: the floor of the HIGHS back end."""
    h = highspy._Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("presolve", "off")
    cost, lower, upper = np.ones(columns), np.zeros(columns), np.full(columns, highspy.kHighsInf)
    starts = np.arange(0, ROWS * columns, ROWS, dtype=np.int32)
    index = np.tile(np.arange(ROWS, dtype=np.int32), columns)
    integrality = np.zeros(columns, dtype=np.int32)

    def solve(M, b):
        values = np.ascontiguousarray(M.T).reshape(-1)
        h.passModel(columns, ROWS, values.size, 1, 1, 0.0, cost, lower, upper, b, b, starts, index, values,
                    integrality)
        h.run()
        optimal = h.getModelStatus() == highspy.HighsModelStatus.kOptimal
        return h.getInfo().objective_function_value if optimal else np.nan

    return solve


def main(columns: int = 51, count: int = 300) -> None:
    highs, clarabel = TimeLP(ROWS, columns, "HIGHS"), TimeLP(ROWS, columns)
    ones = np.ones(columns)
    options = {
        "TimeLP HIGHS (highspy directly; lp_select)": lambda M, b: highs.solve(M, b).total_time,
        "  HiGHS passModel + run alone": highs_alone(columns),
        "scipy linprog(method='highs')": lambda M, b: _value(linprog(ones, A_eq=M, b_eq=b, method="highs").fun),
        "cvxpy cached problem, HIGHS": cvxpy_solve(columns, "HIGHS"),
        "cvxpy cached problem, CLARABEL, no polish": cvxpy_solve(columns, "CLARABEL"),
        "TimeLP CLARABEL (cvxpy cached + polish)": lambda M, b: clarabel.solve(M, b).total_time,
    }
    data = problems(columns, count)
    for M, b in data[:3]:  # compile and warm up
        for solve in options.values():
            solve(M, b)
    seconds = {name: [] for name in options}
    values = {name: [] for name in options}
    for M, b in data:
        for name, solve in options.items():
            started = time.perf_counter()
            values[name].append(solve(M, b))
            seconds[name].append(time.perf_counter() - started)
    reference = np.array(values["TimeLP CLARABEL (cvxpy cached + polish)"])
    feasible = int(np.isfinite(reference).sum())
    print(f"{ROWS} x {columns} LP, {count} seeded problems ({feasible} feasible): ms per solve (median, mean), "
          f"max |T - T_clarabel| / T")
    for name in options:
        ms = 1e3 * np.array(seconds[name])
        gap = np.nanmax(np.abs(np.array(values[name], dtype=float) - reference) / reference)
        print(f"  {name:45s} {np.median(ms):7.3f} {ms.mean():7.3f}   {gap:.1e}")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
