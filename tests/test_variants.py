"""Variants: named partial specs merged over the base, run from the same seed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import EXPERIMENTS

from swarmctl.experiment.build import build
from swarmctl.experiment.loader import SpecError, load_experiment
from swarmctl.experiment.sweep import load_plan, run_key

ROOT = Path(__file__).resolve().parents[1]
BASE = (Path(__file__).parent / "data" / "base.yaml").read_text()


@pytest.fixture
def write(tmp_path):
    def write(text: str) -> Path:
        path = tmp_path / "spec.yaml"
        path.write_text(text)
        return path

    return write


def test_variants_merge_over_the_base(write):
    path = write(BASE + "variants:\n  loose: {controller: {tol: 0.1}}\n  base: {}\n"
                 "  rand: {controller: {kind: random}}\n")
    experiment = load_experiment(path)
    names = [name for name, _ in experiment.runs]
    assert names == ["loose", "base", "rand"]
    runs = dict(experiment.runs)
    assert runs["loose"].controller.tol == 0.1 and runs["loose"].controller.kind == "greedy"
    assert runs["base"].controller.tol == experiment.spec.controller.tol
    # a new kind drops the keys the old kind had alone (solver) and keeps the shared ones
    assert runs["rand"].controller.kind == "random"
    assert runs["rand"].controller.max_steps == experiment.spec.controller.max_steps
    assert all(spec.variants == {} for spec in runs.values())
    assert len({run_key(spec) for spec in runs.values()}) == 3


def test_variants_share_the_initial_conditions(write):
    path = write(BASE + "variants:\n  a: {}\n  b: {controller: {kind: random}}\n  c: {noise: {thrust_sigma: 0.2}}\n")
    problems = [build(spec) for _, spec in load_experiment(path).runs]
    for p in problems[1:]:
        np.testing.assert_array_equal(p.state.positions, problems[0].state.positions)
        np.testing.assert_array_equal(p.state.thrust, problems[0].state.thrust)
        np.testing.assert_array_equal(p.goal.d, problems[0].goal.d)


def test_variant_errors_name_the_variant_and_its_line(write):
    text = BASE + "variants:\n  ok: {}\n  bad:\n    controller: {tl: 3}\n  worse: {swarm: {n: 0}}\n"
    path = write(text)
    with pytest.raises(SpecError) as info:
        load_experiment(path)
    lines = info.value.lines
    bad_line = text.splitlines().index("    controller: {tl: 3}") + 1
    assert f"{path}:{bad_line}: variants.bad: controller.tl: unknown key; did you mean 'tol'?" in lines[0]
    assert any("variants.worse: swarm.n: expected a number >= 1, got 0" in line for line in lines)
    assert len(lines) == 2


def test_variant_that_breaks_a_base_constraint_is_reported(write):
    # A planar variant of a spec with explicit 3D rows: the rows are the base's, the problem the variant's.
    text = BASE.replace("  positions: {sample: normal, scale: 5}", "  positions: [[0, 0, 0], [1, 0, 0], [0, 1, 0]]")
    path = write(text + "variants:\n  flat: {swarm: {dim: 2}}\n")
    with pytest.raises(SpecError) as info:
        load_experiment(path)
    assert all("variants.flat: swarm.positions." in line and "expected 2 numbers" in line
               for line in info.value.lines)


def test_nested_variants_are_rejected(write):
    path = write(BASE + "variants:\n  a: {variants: {b: {}}}\n")
    with pytest.raises(SpecError) as info:
        load_experiment(path)
    assert "variants.a.variants: expected a key of the run config, got variants" in info.value.lines[0]


@pytest.mark.parametrize("key", ["experiment", "sweep", "repetitions", "limits"])
def test_a_variant_that_sets_a_key_of_the_plan_is_refused_naming_it(write, key):
    """It was ignored (``experiment``: recorded as another experiment)."""
    value = {"experiment": "other", "sweep": "{swarm.n: [3, 4]}", "repetitions": 3, "limits": "{runs: 5}"}[key]
    path = write(BASE + f"variants:\n  a: {{{key}: {value}}}\n  b: {{}}\n")
    with pytest.raises(SpecError) as info:
        load_experiment(path)
    assert len(info.value.lines) == 1, info.value.lines
    assert f"variants.a.{key}: expected a key of the run config, got {key}" in info.value.lines[0]


@pytest.mark.parametrize(("overrides", "values"), [
    (["swarm.n=3,5", "swarm.n=4"], None), (["swarm.n=4", "swarm.n=3,5"], [3, 5]),
    (["swarm.n=3,5", "swarm.n=6,7"], [6, 7])])
def test_the_last_override_of_a_key_wins(overrides, values):
    plan = load_plan(EXPERIMENTS / "greedy.yaml", overrides)
    assert plan.axes.get("swarm.n") == values
    assert {task.spec.swarm.n for task in plan.tasks} == set(values or [4])


def test_every_shipped_spec_is_valid():
    specs = sorted((ROOT / "experiments").rglob("*.yaml"))
    assert len(specs) >= 10
    for path in specs:
        experiment = load_experiment(path)
        assert experiment.runs, path


def test_a_speed_with_explicit_thrust_rows_is_refused_in_one_line():
    """The rows carry their own speed: a speed sweep over them labelled runs speed 3 that moved at 1."""
    with pytest.raises(SpecError) as info:
        load_plan(EXPERIMENTS / "greedy.yaml", ["swarm.thrust=[[1, 0, 0], [0, 1, 0], [0, 0, 1]]", "swarm.speed=1,3"])
    assert len(info.value.lines) == 1, info.value.lines
    assert "swarm.speed: expected no speed with explicit thrust rows" in info.value.lines[0]
    assert load_plan(EXPERIMENTS / "greedy.yaml", ["swarm.thrust=[[1, 0, 0], [0, 1, 0], [0, 0, 1]]"]).tasks


def test_sweeping_a_whole_section_makes_no_note(write):
    path = write(BASE + "sweep:\n  swarm: [{n: 3}, {n: 4}]\n")
    plan = load_plan(path)
    assert plan.notes == () and [cell.spec.swarm.n for cell in plan.cells] == [3, 4]
    shadowed = load_plan(write(BASE + "sweep:\n  swarm: [{n: 3}, {n: 4}]\nvariants:\n  a: {swarm: {n: 5}}\n"))
    assert len(shadowed.notes) == 1 and "variant a sets swarm" in shadowed.notes[0]
