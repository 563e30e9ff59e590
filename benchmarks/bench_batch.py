"""Runs advanced as one batch against the same loop run after run, the same runs side by side in one process.

For each batch size B the runs ``(0, 0) .. (0, B - 1)`` of one spec variant are built twice;
one copy goes through ``simulate`` run after run, the other through ``simulate_runs``
(``share_identical=False``, so every run is computed). Prints both times, the time per
run-step, the ratio and whether every run came out bit-identical (status, message, steps,
positions). Defaults: Fig. 7d's perturbed variant (ten agents, exact greedy, thrust noise).

Run: ``.venv/bin/python benchmarks/bench_batch.py [SPEC VARIANT SIZES [OVERRIDE ...]]``, e.g.
``benchmarks/bench_batch.py experiments/paper/fig7b.yaml random 1,10,50,200 swarm.n=10
controller.max_steps=300`` for random rotations (docs/batching.md has the numbers).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from swarmctl.experiment.build import build
from swarmctl.experiment.loader import load_experiment
from swarmctl.sim.loop import simulate, simulate_runs

ROOT = Path(__file__).resolve().parents[1]


def one_run(p):
    return simulate(p.state, p.goal, p.controller, p.stop, p.rng, disturbances=p.disturbances, noise_rng=p.noise_rng)


def main(spec_path: str, variant: str, sizes: list[int], overrides: list[str]) -> None:
    spec = dict(load_experiment(spec_path, overrides).runs)[variant]
    one_run(build(spec, (9, 9)))  # imports and caches, outside the timings
    simulate_runs([build(spec, (9, 9))])
    for size in sizes:
        keys = [(0, r) for r in range(size)]
        ones, batch = [build(spec, k) for k in keys], [build(spec, k) for k in keys]
        start = time.perf_counter()
        expected = [one_run(p) for p in ones]
        middle = time.perf_counter()
        got = simulate_runs(batch, share_identical=False)
        end = time.perf_counter()
        same = all((a.status, a.message, a.steps) == (b.status, b.message, b.steps)
                   and np.array_equal(a.positions, b.positions) for a, b in zip(expected, got))
        steps = sum(r.steps for r in expected)
        loop, batched = middle - start, end - middle
        print(f"{Path(spec_path).name}:{variant} {' '.join(overrides)} B={size} n={spec.swarm.n}: {steps} run-steps; "
              f"one-run loop {loop:.2f} s ({loop / steps * 1e6:.0f} us/run-step), batch {batched:.2f} s "
              f"({batched / steps * 1e6:.1f} us/run-step), ratio {loop / batched:.1f}x, bit-identical {same}",
              flush=True)


if __name__ == "__main__":
    args = sys.argv[1:]
    if args:
        main(args[0], args[1], [int(s) for s in args[2].split(",")], args[3:])
    else:
        main(str(ROOT / "experiments/paper/fig7d.yaml"), "perturbed", [1, 10, 50, 200], [])
