"""Every controller kind is found from the registry: settings, rules, factory, metrics."""

from __future__ import annotations

import numpy as np
import pytest

from swarmctl.control import metrics as m
from swarmctl.control import registry
from swarmctl.control.base import Controller
from swarmctl.control.lp_plan import LPPlan, LPSettings
from swarmctl.core.goals import Goal
from swarmctl.core.swarm import SwarmState
from swarmctl.experiment.build import build
from swarmctl.experiment.consistency import consistency_problems
from swarmctl.experiment.spec import ExperimentSpec
from swarmctl.sim.loop import simulate

KINDS = list(registry.kinds())


def spec_for(kind: str, **controller) -> ExperimentSpec:
    n = 1 if kind == "steer" else 3
    goal = {"kind": "start"} if kind == "orbit" else {"kind": "points"}
    return ExperimentSpec.model_validate({
        "experiment": "registry", "seed": 3, "swarm": {"n": n}, "goal": goal,
        "controller": {"kind": kind, "max_steps": 40, **controller},
    })


def test_the_built_in_kinds_are_registered_in_order():
    assert KINDS == ["greedy", "random", "lp", "lp_select", "orbit", "steer", "optimal"]


@pytest.mark.parametrize("kind", KINDS)
def test_each_kind_builds_its_controller_from_its_settings(kind):
    entry = registry.kind(kind)
    spec = spec_for(kind)
    assert isinstance(spec.controller, entry.settings)
    controller = build(spec).controller
    assert isinstance(controller, entry.controller) and isinstance(controller, Controller)
    assert controller.name == kind


@pytest.mark.parametrize("kind", KINDS)
def test_reported_metrics_are_the_declared_ones(kind):
    problem = build(spec_for(kind))
    result = simulate(problem.state, problem.goal, problem.controller, problem.stop, problem.rng)
    declared = {m.name for m in registry.kind(kind).metrics}
    assert set(result.metrics) <= declared
    if declared:
        assert result.metrics, f"{kind} declares {sorted(declared)} but reported none"


def test_the_spec_schema_lists_every_kind():
    schema = ExperimentSpec.model_json_schema()
    names = {definition["properties"]["kind"]["const"]
             for definition in schema["$defs"].values() if "kind" in definition.get("properties", {})
             and "const" in definition["properties"]["kind"] and "tol" in definition["properties"]}
    assert names == set(KINDS)


@pytest.mark.parametrize("kind", [k for k in KINDS if 2 not in registry.kind(k).controller.dims])
def test_one_rule_for_planar_swarms_in_the_spec_and_at_reset(kind):
    problems = consistency_problems(2, 2, {}, {"kind": "origin"}, {"kind": kind})
    (_, message), = [p for p in problems if p[0] == ("controller", "kind")]
    assert message.startswith("expected a controller for planar swarms (greedy, orbit, steer)")
    controller = build(spec_for(kind)).controller
    planar = SwarmState.create(np.zeros((2, 2)), np.eye(2))
    with pytest.raises(ValueError) as at_reset:
        controller.reset(planar, Goal.origin(2, dim=2), np.random.default_rng(0))
    assert str(at_reset.value) == message[0].upper() + message[1:]


def test_unknown_kind_and_duplicate_registration_are_refused():
    with pytest.raises(ValueError, match=r"controller kind, one of 'greedy'.*got 'pid'"):
        registry.kind("pid")
    entry = registry.kind("greedy")
    with pytest.raises(ValueError, match="new controller kind"):
        registry.register(registry.ControllerKind(entry.controller, metrics=entry.metrics[:-1] + (m.SEGMENTS,)))

    class Mislabelled(entry.controller):
        name = "mislabelled"

    with pytest.raises(ValueError, match=r"Expected Mislabelled.Settings, a ControllerSettings with kind: "
                                         r"Literal\['mislabelled'\], got GreedySettings"):
        registry.register(registry.ControllerKind(Mislabelled))
    assert "mislabelled" not in registry.kinds()


def test_a_controller_takes_its_validated_settings():
    """One source of options: the model. ``of`` validates keywords through it, ``settings()``
    is its dump without the stop rule."""
    controller = LPPlan.of(rotations=50, order="sorted")
    assert controller.config == LPSettings(kind="lp", rotations=50, order="sorted")
    assert controller.settings() == {"kind": "lp", "sampler": "euler-xyx", "rotations": 50, "order": "sorted"}
    assert LPPlan().config == LPSettings(kind="lp")
    with pytest.raises(ValueError, match="rotations"):
        LPPlan.of(rotations=0)
    spec = spec_for("lp", rotations=50, order="sorted")
    assert build(spec).controller.config is spec.controller
