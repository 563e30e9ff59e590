"""`swarmctl view`: the recordings of a results directory combined into one .rrd or opened in the
viewer; bad input and a missing display exit 2 with one line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rerun")

from helpers import EXPERIMENTS, invoke, run_spec
from rerun.chunk import RrdReader

RERUN = Path(sys.executable).with_name("rerun")


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("view") / "greedy"
    run_spec(EXPERIMENTS / "greedy.yaml", out, "controller.max_steps=40")
    return out


def _names(path: Path) -> dict[str, str]:
    """recording id -> recording name, of every recording in the file."""
    reader = RrdReader(path)
    names = {}
    for store in reader.recordings():
        for chunk in reader.stream(store=store).filter(content="/__properties").to_chunks():
            batch = chunk.to_record_batch()
            if "RecordingInfo:name" in batch.schema.names:
                names[store.recording_id] = batch.column("RecordingInfo:name").to_pylist()[0][0]
    return names


def test_out_combines_every_selected_recording_with_its_name(results, tmp_path):
    out = tmp_path / "all.rrd"
    result = invoke("view", results, "--out", out, allow_traceback=False)
    assert result.exit_code == 0, result.output
    verify = subprocess.run([str(RERUN), "rrd", "verify", str(out)], capture_output=True, text=True, timeout=60,
                            check=False)
    assert verify.returncode == 0, verify.stderr
    names = _names(out)
    assert sorted(n for n in names.values() if "compared" not in n) == ["greedy [exact] grid 0 rep 0",
                                                                       "greedy [nelder_mead] grid 0 rep 0"]
    (compare,) = [s for s in RrdReader(out).recordings() if s.application_id == "swarmctl-compare"]
    entities = {c.entity_path for c in RrdReader(out).stream(store=compare).to_chunks()}
    assert {"/compare/grid_0/exact/0", "/compare/grid_0/nelder_mead/0"} <= entities


def test_a_variant_alone(results, tmp_path):
    out = tmp_path / "one.rrd"
    assert invoke("view", results, "--variant", "exact", "--out", out).exit_code == 0
    assert list(_names(out).values()) == ["greedy [exact] grid 0 rep 0"]  # one run: no comparison


@pytest.mark.parametrize("args, words", [
    (["--variant", "nope"], "--variant"),
    (["--run", "0123"], "--run"),
])
def test_bad_selection_exits_2(results, tmp_path, args, words):
    result = invoke("view", results, *args, "--out", tmp_path / "x.rrd", allow_traceback=False)
    assert result.exit_code == 2 and words in result.output and len(result.output.strip().splitlines()) == 1


def test_not_a_results_directory_exits_2(tmp_path):
    result = invoke("view", tmp_path, "--out", tmp_path / "x.rrd", allow_traceback=False)
    assert result.exit_code == 2 and "RESULTS_DIR" in result.output


def test_no_display_exits_2_without_hanging(results, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    result = invoke("view", results, allow_traceback=False)
    assert result.exit_code == 2 and "--web" in result.output and "--out" in result.output


def test_web_runs_the_web_viewer(results, monkeypatch):
    import swarmctl.cli.view_command as view

    seen = []
    monkeypatch.setattr(view.subprocess, "run",
                        lambda command, check: seen.append(command) or subprocess.CompletedProcess(command, 0))
    assert invoke("view", results, "--web", "--run", _keys(results)[0]).exit_code == 0
    (command,) = seen
    assert command[1] == "--web-viewer" and command[2].endswith(".rrd")


def _keys(results: Path) -> list[str]:
    import pandas as pd

    return pd.read_parquet(results / "runs" / "part-00000.parquet")["run_key"].tolist()
