"""A researcher's own controller runs without editing swarmctl: from a file next to the spec
(the worked example of docs/adding-a-controller.md, taken from its code blocks) and from an
entry point; its settings errors, its schema, its metric column, its manifest entry and its
run keys."""

from __future__ import annotations

import hashlib
import json
import re
import sys
import types
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import invoke

from swarmctl.control import registry
from swarmctl.experiment import plugins, spec
from swarmctl.experiment.sweep import load_plan
from swarmctl.io.tables import METRICS

DOC = Path(__file__).resolve().parents[1] / "docs" / "adding-a-controller.md"


def block(name: str) -> str:
    """The code block right after the line that names ``name`` in the doc."""
    found = re.search(rf"`{re.escape(name)}`[^\n]*\n\n```\w+\n(.*?)```", DOC.read_text(), re.S)
    assert found, f"no code block for {name} in {DOC}"
    return found.group(1)


@pytest.fixture(autouse=True)
def forget_plugins():
    """The registry, the loaded plugins and the spec model as they were before each test."""
    kinds, recorded, loaded = dict(registry._KINDS), dict(registry._RECORDED), dict(plugins._LOADED)
    entry_points = plugins._entry_points_loaded
    yield
    for name in set(plugins._LOADED) - set(loaded):
        sys.modules.pop(name, None)
    registry._KINDS.clear()
    registry._KINDS.update(kinds)
    registry._RECORDED.clear()
    registry._RECORDED.update(recorded)
    plugins._LOADED.clear()
    plugins._LOADED.update(loaded)
    plugins._entry_points_loaded = entry_points
    spec.refresh()


@pytest.fixture
def example(tmp_path) -> Path:
    """The doc's nudge.py and nudge.yaml, written into a folder of their own; the spec's path."""
    folder = tmp_path / "experiment"
    folder.mkdir()
    (folder / "nudge.py").write_text(block("nudge.py"))
    (folder / "nudge.yaml").write_text(block("nudge.yaml"))
    return folder / "nudge.yaml"


def runs(out: Path) -> pd.DataFrame:
    return pd.read_parquet(out / "runs").sort_values("repetition").reset_index(drop=True)


@pytest.mark.parametrize("repetitions", ["1", "4"])
def test_the_example_runs_through_swarmctl_run_and_is_the_exact_greedy_at_fraction_1(example, tmp_path, repetitions):
    """-r 4: the repetitions of one grid point go to the runner as one batch (today's engine
    runs them one by one, the batched one asks each run's controller in turn): the same results."""
    out, greedy = tmp_path / "nudge", tmp_path / "greedy"
    common = ["controller.max_steps=60", "-r", repetitions, "--quiet"]
    result = invoke("run", example, "controller.fraction=1", *common, "--out", out, allow_traceback=False)
    assert result.exit_code == 0, result.output
    assert invoke("run", example, "plugins=[]", "controller={kind: greedy, max_steps: 60}", *common[1:],
                  "--out", greedy).exit_code == 0
    mine, exact = runs(out), runs(greedy)
    assert len(mine) == int(repetitions) and set(mine["controller"]) == {"nudge"}
    assert (mine["holds"] == mine["steps"]).all()  # its declared metric, a typed column
    assert pd.api.types.is_integer_dtype(mine["holds"])
    assert mine["steps"].tolist() == exact["steps"].tolist()
    np.testing.assert_allclose(mine["final_objective"], exact["final_objective"], rtol=1e-9)
    steps = pd.read_parquet(out / "steps").groupby("run_key")["objective"]
    assert all(np.all(np.diff(v.to_numpy()) <= 1e-12 * v.iloc[0]) for _, v in steps)

    manifest = json.loads((out / "manifest.json").read_text())
    (entry,) = manifest["plugins"]
    file = example.parent / "nudge.py"
    assert entry == {"module": "nudge", "version": "sha256:" + hashlib.sha256(file.read_bytes()).hexdigest(),
                     "kinds": ["nudge"], "origin": str(file.resolve()),
                     "metrics": [{"name": "holds", "dtype": "int64", "description": "holds the damped greedy made"}]}
    assert manifest["spec"]["plugins"] == ["nudge"]


def test_a_damped_step_never_increases_the_objective(example, tmp_path):
    out = tmp_path / "out"
    assert invoke("run", example, "controller.max_steps=50", "--out", out, "--quiet").exit_code == 0
    (run,) = runs(out).itertuples()
    objective = pd.read_parquet(out / "steps")["objective"].to_numpy()
    assert np.all(np.diff(objective) < 0) and run.final_objective == objective[-1] < run.initial_objective


def test_its_settings_errors_are_one_line_naming_the_key(example, tmp_path):
    cases = {
        "controller.fraction=2": "error: override 'controller.fraction=2': controller.fraction: expected a number "
                                 "<= 1.0, got 2",
        "controller.fractoin=0.5": "controller.fractoin: unknown key; did you mean 'fraction'?",
        "controller.kind=nudj": "controller.kind: expected one of 'greedy', 'random', 'lp', 'lp_select', 'orbit', "
                                "'steer', 'optimal', 'nudge', got 'nudj'; did you mean 'nudge'?",
    }
    for override, line in cases.items():
        result = invoke("run", example, override, "--out", tmp_path / "out", allow_traceback=False)
        assert result.exit_code == 2 and len(result.stderr.splitlines()) == 1, result.output
        assert line in result.stderr, result.stderr
    assert not (tmp_path / "out").exists()


def test_a_plugin_that_is_missing_or_broken_is_one_line(example, tmp_path):
    folder = example.parent
    (folder / "boom.py").write_text("import numpy\n\nraise RuntimeError('no such model')\n")
    (folder / "quiet.py").write_text("x = 1\n")
    cases = {
        "plugins=[nudhe]": f"nudge.yaml:2: plugins.0: expected a module nudhe.py next to the spec ({folder.resolve()}) "
                           "or on the Python path, got none named 'nudhe'",
        "plugins=[nudge,boom]": f"plugins.1: expected module boom ({(folder / 'boom.py').resolve()}) to import, got "
                                f"RuntimeError: no such model ({(folder / 'boom.py').resolve()}:3)",
        "plugins=[quiet]": "plugins.0: expected module quiet to register a controller kind (register(ControllerKind("
                           f"...)) at its import), got none from {(folder / 'quiet.py').resolve()}",
        "plugins=[3]": "plugins.0: expected a module name such as my_controllers, got 3",
        "plugins=nudge": "plugins: expected a list of module names, got 'nudge'",
    }
    for override, line in cases.items():
        result = invoke("run", example, override, "--out", tmp_path / "out", allow_traceback=False)
        assert result.exit_code == 2 and len(result.stderr.splitlines()) == 1, result.output
        assert line in result.stderr, result.stderr
    assert not (tmp_path / "out").exists()


def test_schema_lists_the_plugin_of_a_spec(example):
    def settings(*args) -> dict:
        result = invoke("schema", *args)
        assert result.exit_code == 0, result.output
        return {name: d for name, d in json.loads(result.stdout)["$defs"].items() if "tol" in d.get("properties", {})}

    built_in = settings()
    listed = settings("--spec", example)
    assert listed["NudgeSettings"]["properties"]["fraction"]["exclusiveMinimum"] == 0
    assert set(listed) - set(built_in) == {"NudgeSettings"}
    bad = invoke("schema", "--spec", example.parent / "missing.yaml")
    assert bad.exit_code == 2 and "spec file not found" in bad.stderr


def test_run_keys_follow_the_plugin_code_and_the_spec_hash_does_not(example):
    first = load_plan(example)
    spec_hash, keys = first.spec.spec_hash(), {t.key for t in first.tasks}
    for loaded in (plugins._LOADED, sys.modules, registry._KINDS):  # as a new process would start
        del loaded["nudge"]
    (example.parent / "nudge.py").write_text(block("nudge.py") + "\n# the same code, another file\n")
    second = load_plan(example)
    assert second.spec.spec_hash() == spec_hash
    assert keys.isdisjoint(t.key for t in second.tasks)
    plain = load_plan(example, ["plugins=[]", "controller={kind: greedy}"])
    assert plugins.used(plain.tasks[0].spec) == []


def test_metric_columns_follow_plugins_loaded_later(example):
    assert "holds" not in METRICS
    load_plan(example)
    assert METRICS["holds"][1] == "holds the damped greedy made" and "holds" in list(METRICS)


def test_an_entry_point_registers_its_kinds_without_a_plugins_key(example, tmp_path, monkeypatch):
    """An installed package's entry point, faked: ``entry_points(group=...)`` answers with one
    whose import registers the example's controller; its distribution's version is its version."""
    package = tmp_path / "site"
    package.mkdir()
    (package / "nudge_package.py").write_text(block("nudge.py"))
    monkeypatch.syspath_prepend(str(package))
    version = {"value": "1.2.0"}

    def entry_points(group):
        point = types.SimpleNamespace(name="nudge", value="nudge_package", module="nudge_package",
                                      dist=types.SimpleNamespace(name="nudge-package", version=version["value"]))
        point.load = lambda: __import__(point.module)
        return [point] if group == plugins.ENTRY_POINTS else []

    monkeypatch.setattr(plugins, "entry_points", entry_points)
    plugins._entry_points_loaded = False
    out = tmp_path / "out"
    result = invoke("run", example, "plugins=[]", "controller.max_steps=20", "--out", out, "--quiet")
    assert result.exit_code == 0, result.output
    (entry,) = json.loads((out / "manifest.json").read_text())["plugins"]
    assert entry["module"] == "nudge_package" and entry["version"] == "1.2.0" and entry["kinds"] == ["nudge"]
    assert entry["origin"] == "entry point nudge = nudge_package of swarmctl.controllers (nudge-package)"
    key = runs(out)["run_key"].iloc[0]
    plugins._LOADED["nudge_package"] = {**plugins._LOADED["nudge_package"], "version": "1.3.0"}  # upgraded
    assert load_plan(example, ["plugins=[]", "controller.max_steps=20"]).tasks[0].key != key


def test_an_entry_point_that_does_not_import_is_one_line(example, monkeypatch):
    def broken():
        raise ImportError("cannot import name 'Nudge'")

    point = types.SimpleNamespace(name="nudge", value="nudge_package", module="nudge_package", load=broken,
                                  dist=types.SimpleNamespace(name="nudge-package", version="1.2.0"))
    monkeypatch.setattr(plugins, "entry_points", lambda group: [point])
    plugins._entry_points_loaded = False
    result = invoke("validate", example, allow_traceback=False)
    assert result.exit_code == 2, result.output
    assert result.stderr.startswith("error: expected entry point nudge = nudge_package of swarmctl.controllers "
                                    "(nudge-package) to import, got ImportError: cannot import name 'Nudge' (")


@pytest.mark.slow
@pytest.mark.parametrize("how", [["--jobs", "2"], ["--scheduler", "local:2"]], ids=["processes", "dask"])
def test_workers_load_the_same_plugin(example, tmp_path, how):
    if how[0] == "--scheduler":
        pytest.importorskip("distributed")
    inline, other = tmp_path / "inline", tmp_path / "other"
    grid = ["controller.fraction=0.5,1", "controller.max_steps=40", "-r", "2", "--quiet"]
    assert invoke("run", example, *grid, "--out", inline).exit_code == 0
    result = invoke("run", example, *grid, "--out", other, *how)
    assert result.exit_code == 0, result.output
    steps = "steps/part-00000.parquet"
    assert (other / steps).read_bytes() == (inline / steps).read_bytes()
    columns = ["run_key", "status", "steps", "final_objective", "holds"]
    pd.testing.assert_frame_equal(runs(other)[columns], runs(inline)[columns])
