"""Every shipped spec gives the tables stored before the one-engine rewrite, to the bit
(``tests/regression.py`` says how they were made and what a digest holds)."""

from __future__ import annotations

import pytest
from helpers import EXPERIMENTS, invoke
from regression import CASES, COMMON, digest, stored


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
def test_shipped_spec_gives_its_stored_tables(case, tmp_path):
    spec, overrides = CASES[case]
    result = invoke("run", EXPERIMENTS / spec, *overrides, *COMMON, "--out", tmp_path / case, "--quiet")
    assert result.exit_code == 0, result.output
    found, expected = digest(tmp_path / case), stored(case)
    assert set(found) == set(expected)
    for table, want in expected.items():
        got = found[table]
        assert got["rows"] == want["rows"], f"{table}: {got['rows']} rows, stored {want['rows']}"
        changed = [c for c in want["columns"] if got["columns"].get(c) != want["columns"][c]]
        assert not changed and set(got["columns"]) == set(want["columns"]), \
            f"{table}: columns differ from the stored results: {changed or set(got['columns']) ^ set(want['columns'])}"


def test_the_digest_sees_one_changed_bit(tmp_path):
    """The comparison above can fail: one float moved by one ulp changes its column's digest."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    values = np.array([0.1, 0.2, 0.3])
    for name, column in (("a", values), ("b", np.nextafter(values, 1.0))):
        (tmp_path / name / "steps").mkdir(parents=True)
        pq.write_table(pa.table({"run_key": ["k"] * 3, "step": [0, 1, 2], "objective": column,
                                 "wall_seconds": [float(len(name))] * 3}), tmp_path / name / "steps" / "p.parquet")
    a, b = digest(tmp_path / "a")["steps"]["columns"], digest(tmp_path / "b")["steps"]["columns"]
    assert a["objective"] != b["objective"] and a["step"] == b["step"] and "wall_seconds" not in a
