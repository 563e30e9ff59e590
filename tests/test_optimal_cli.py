"""The optimal planner through `swarmctl run`: experiments/optimal.yaml, lp_vs_optimal.yaml
and the optimal variant of lp.yaml."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from swarmctl.cli import app

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def runs(tmp_path: Path, name: str, *overrides: str) -> pd.DataFrame:
    out = tmp_path / name
    result = CliRunner().invoke(app, ["run", str(EXPERIMENTS / f"{name}.yaml"), *overrides, "--out", str(out),
                                      "--quiet"])
    assert result.exit_code == 0, result.output
    table = out / "runs.parquet" if (out / "runs.parquet").exists() else out / "runs"
    return pd.read_parquet(table).set_index("variant")


def test_optimal_scenario(tmp_path):
    table = runs(tmp_path, "optimal")
    assert {"optimal_time", "segments", "solver_status", "plan_time", "residual"} <= set(table.columns)
    reached = table.drop(index=["four_points", "four_points_closest"])
    assert (reached["status"] == "converged").all(), reached["message"].to_dict()
    assert (reached["solver_status"] == "optimal").all()
    assert (reached["residual"] <= 1e-8).all()
    assert (reached["segments"] <= 4).all()
    np.testing.assert_allclose(reached["plan_time"], reached["optimal_time"], rtol=1e-9)
    np.testing.assert_allclose(reached["total_time"], reached["optimal_time"], rtol=1e-9)
    assert table.loc["two_meet", "segments"] == 1
    assert (table.loc[["three_points", "four_meet", "four_chase"], "segments"] <= 3).all()
    assert table.loc["four_meet", "optimal_time"] == pytest.approx(table.loc["four_chase", "optimal_time"])
    assert table.loc["two_points", "optimal_time"] == pytest.approx(table.loc["two_points_scs", "optimal_time"],
                                                                    rel=1e-6)
    infeasible = table.loc["four_points"]
    assert infeasible["status"] == "infeasible" and infeasible["solver_status"] == "infeasible"
    assert "least-squares residual" in infeasible["message"] and infeasible["steps"] == 0
    closest = table.loc["four_points_closest"]
    assert closest["status"] == "done" and closest["solver_status"] == "optimal"
    assert closest["residual"] == pytest.approx(infeasible["residual"], rel=1e-9)


def test_lp_against_the_optimum(tmp_path):
    table = runs(tmp_path, "lp_vs_optimal")
    lp = table.drop(index="optimal")
    assert list(lp.index) == [f"lp_{N}" for N in (20, 50, 100, 200, 500, 1000, 5000)]
    assert (lp["solver_status"] == "optimal").all()
    assert (lp["time_ratio"] >= 1 - 1e-6).all(), lp["time_ratio"].to_dict()
    assert lp.loc["lp_5000", "time_ratio"] <= 1.01
    assert lp.loc["lp_20", "time_ratio"] > lp.loc["lp_5000", "time_ratio"]
    assert (lp["optimal_time"] == table.loc["optimal", "optimal_time"]).all()
    assert table.loc["optimal", "time_ratio"] == pytest.approx(1.0, abs=1e-9)


def test_planner_optimal_in_the_lp_scenario(tmp_path):
    table = runs(tmp_path, "lp", "record.rerun=false")
    row = table.loc["optimal"]
    assert row["controller"] == "optimal" and row["status"] == "converged"
    assert row["segments"] <= 3 and row["residual"] < 1e-8
    assert (table["optimal_time"] == row["optimal_time"]).all()
    assert (table["total_time"] >= row["total_time"] * (1 - 1e-9)).all()
