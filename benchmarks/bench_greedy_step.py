"""One greedy rotation choice three ways, measured side by side in one process.

* exact: Wahba's problem by one 3x3 SVD (swarmctl's ``best_rotation``);
* align_vectors: scipy's ``Rotation.align_vectors`` on the same problem;
* nelder-mead: the reference code's approach, ``fminsearch`` over XYX angles from a
  random start in [-pi, pi]^3 (scipy's Nelder-Mead).

Prints the time per call of each relative to the exact solver, and the rate of
decrease ``sum_i r_i . R v_i`` each achieves relative to the exact optimum (1 is the
best possible). Run: ``.venv/bin/python benchmarks/bench_greedy_step.py``.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from swarmctl.control.feedback import best_rotation
from swarmctl.core.rotations import rx, ry


def _problems(count: int, n: int, rng: np.random.Generator):
    for _ in range(count):
        r = rng.normal(size=(n, 3)) * 3
        v = rng.random((n, 3))
        yield r, v / np.linalg.norm(v, axis=1, keepdims=True)


def _rate(R, r, v):
    return float(np.sum(r * (v @ R.T)))


def exact(r, v, rng):
    return best_rotation(r, v)


def align(r, v, rng):
    return Rotation.align_vectors(r, v)[0].as_matrix()


def nelder_mead(r, v, rng):
    def negative_rate(angles):
        a, b, c = angles
        return -_rate(rx(a) @ ry(b) @ rx(c), r, v)

    best = minimize(negative_rate, rng.uniform(-np.pi, np.pi, 3), method="Nelder-Mead")
    a, b, c = best.x
    return rx(a) @ ry(b) @ rx(c)


def main(count: int = 200, n: int = 3, seed: int = 0, rounds: int = 3) -> None:
    problems = list(_problems(count, n, np.random.default_rng(seed)))
    solvers = {"exact": exact, "align_vectors": align, "nelder-mead": nelder_mead}
    optimum = [_rate(exact(r, v, None), r, v) for r, v in problems]
    for solver in solvers.values():  # warm up imports and caches before timing
        solver(*problems[0], np.random.default_rng(0))
    # Interleave the solvers call by call so that machine noise hits all of them alike;
    # keep each solver's fastest of several rounds.
    seconds = {name: np.inf for name in solvers}
    quality = {}
    for _ in range(rounds):
        totals = {name: 0.0 for name in solvers}
        rates = {name: [] for name in solvers}
        for i, (r, v) in enumerate(problems):
            for name, solver in solvers.items():
                rng = np.random.default_rng(i)
                start = time.perf_counter()
                R = solver(r, v, rng)
                totals[name] += time.perf_counter() - start
                rates[name].append(_rate(R, r, v) / optimum[i])
        for name in solvers:
            seconds[name] = min(seconds[name], totals[name] / count)
            quality[name] = np.array(rates[name])
    print(f"{count} problems, {n} agents; time relative to exact, rate relative to the optimum")
    print(f"{'solver':<14} {'us/call':>9} {'time ratio':>11} {'rate: median':>13} {'worst':>7}")
    for name in solvers:
        print(f"{name:<14} {seconds[name] * 1e6:9.1f} {seconds[name] / seconds['exact']:11.1f} "
              f"{np.median(quality[name]):13.6f} {quality[name].min():7.4f}")


if __name__ == "__main__":
    main()
