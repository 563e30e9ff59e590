"""Stored results of every shipped spec, and the digest they are compared by.

Issue 18 rewrote the engine (one loop over a batch axis for every run); its promise was that
every shipped spec gives the tables it gave before, to the bit. The digests in
``tests/data/regression/`` were written by ``python tests/regression.py --write`` with the
engine as it was before that rewrite (main at 486783b: a one-run loop and a batched twin), so
``tests/test_regression.py`` checks today's engine against results it did not compute itself.

A digest holds, per table (runs, steps, trajectories, goals, agents), the row count and a
SHA-256 of every column's values (rows in key order; floats by their bytes, so equal means
equal to the bit), without the columns that say how or when a run was executed
(``io.tables.EXECUTION_COLUMNS``). Large studies run a prefix of their repetitions (the same
runs: a run's seeds depend on its repetition index, not on how many there are).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data" / "regression"
TABLES = ("runs", "steps", "trajectories", "goals", "agents")
#: How or when a run was executed, never what it computed (io.tables.EXECUTION_COLUMNS, spelled
#: out so that the stored digests do not move when that tuple does).
EXECUTION = ("wall_seconds", "started_at", "plan_seconds", "engine", "batch_size")
_KEYS = ("run_key", "step", "agent", "marker")

#: case -> (spec relative to experiments/, overrides). Small specs run whole.
CASES: dict[str, tuple[str, tuple[str, ...]]] = {
    **{name: (f"{name}.yaml", ()) for name in (
        "chase", "feedback", "greedy", "lp", "meet_mean", "nine_dof", "optimal", "orbit", "perturbation",
        "planar", "steer")},
    "lp_vs_optimal": ("lp_vs_optimal.yaml", ("-r", "2")),
    # The spec as it was when the digest was written (issue 22 rewrote the study): the same runs, the same keys.
    "scaling": ("scaling.yaml", ("-r", "3", "variants={n10: {}, n100: {swarm: {n: 100}, controller: {tol: 5.0}}}",
                                 "seed=7", "controller.max_steps=2000", "controller.stall_steps=2001",
                                 "description='Greedy feedback with thrust perturbations to the origin for n = 10 to "
                                 "100,000 agents'")),
    **{name: (f"paper/{name}.yaml", ()) for name in ("fig2", "fig3", "fig4", "fig5")},
    # The budget the digest was written with (issue 22 raised the spec's): the same runs, the same keys.
    "fig6ab": ("paper/fig6ab.yaml", ("-r", "4", "controller.max_steps=10000")),
    "fig6cd": ("paper/fig6cd.yaml", ("-r", "4")),
    "fig7a": ("paper/fig7a.yaml", ("-r", "2")),
    "fig7b": ("paper/fig7b.yaml", ("-r", "3")),
    "fig7c": ("paper/fig7c.yaml", ("-r", "4")),
    "fig7d": ("paper/fig7d.yaml", ("-r", "6")),
}
#: Every case runs without recordings (they are not tables) and writes its datasets.
COMMON = ("record.rerun=none",)


def _column_digest(column: pa.ChunkedArray) -> str:
    array = column.combine_chunks()
    h = hashlib.sha256(str(array.type).encode())
    if pa.types.is_floating(array.type):
        h.update(array.fill_null(float("nan")).to_numpy(zero_copy_only=False).tobytes())
    else:
        h.update(json.dumps(array.to_pylist(), default=str).encode())
    return h.hexdigest()[:16]


def digest(out: Path) -> dict:
    """Row counts and per-column digests of the tables a results directory holds."""
    found = {}
    for name in TABLES:
        if not (out / name).exists():
            continue
        table = pq.read_table(out / name)
        columns = [c for c in table.column_names if c not in EXECUTION]
        keys = [k for k in _KEYS if k in columns]
        table = table.sort_by([(k, "ascending") for k in keys])
        found[name] = {"rows": table.num_rows, "columns": {c: _column_digest(table.column(c)) for c in columns}}
    return found


def stored(case: str) -> dict:
    return json.loads((DATA / f"{case}.json").read_text())


def _write(swarmctl: str, cases: list[str]) -> None:
    """Run each case with the ``swarmctl`` executable given and store its digest."""
    import subprocess
    import tempfile

    DATA.mkdir(parents=True, exist_ok=True)
    for case in cases:
        spec, overrides = CASES[case]
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / case
            subprocess.run([swarmctl, "run", str(ROOT / "experiments" / spec), *overrides, *COMMON,
                            "--out", str(out), "--quiet"], check=False)
            (DATA / f"{case}.json").write_text(json.dumps(digest(out), indent=1, sort_keys=True) + "\n")
        print(case, "written")


if __name__ == "__main__":
    # python tests/regression.py --write PATH/TO/swarmctl [CASE ...]
    if len(sys.argv) < 3 or sys.argv[1] != "--write":
        sys.exit("usage: python tests/regression.py --write SWARMCTL [CASE ...]")
    _write(sys.argv[2], sys.argv[3:] or list(CASES))
