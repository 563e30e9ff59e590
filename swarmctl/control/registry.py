"""Every controller kind, found by its spec name: class, settings model, rules and metrics.

A controller is a class with its settings model (``Settings``) and ``register(ControllerKind(...))``
in its module, whose name goes into :data:`BUILTIN` below (or a plugin's, :mod:`swarmctl.experiment.plugins`).
Everything else (the spec's ``controller`` union, its cross-field rules, the runner's factory,
the runs table's metric columns, ``swarmctl schema``) is read from here. See ``docs/adding-a-controller.md``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import get_args

from .base import Controller
from .metrics import SHARED, Metric
from .settings import ControllerSettings

#: The modules of ``swarmctl.control`` that register the built-in controllers, in the
#: order of the spec's ``controller`` union.
BUILTIN = ("feedback", "lp_plan", "lp_select", "orbit", "steer", "time_optimal")


@dataclass(frozen=True)
class ControllerKind:
    """One controller kind: the ``controller`` class (its ``name`` is the spec's ``controller.kind``;
    ``controller(settings)`` makes one from its validated ``Settings``) and the ``metrics`` it may report."""

    controller: type[Controller]
    metrics: tuple[Metric, ...] = ()

    @property
    def kind(self) -> str:
        return self.controller.name

    @property
    def settings(self) -> type[ControllerSettings] | None:
        return self.controller.Settings


_KINDS: dict[str, ControllerKind] = {}
_loaded = False


def register(entry: ControllerKind) -> ControllerKind:
    """Add a controller kind; its ``name`` must be new and be its ``Settings``' ``kind`` literal."""
    if entry.kind in _KINDS and _KINDS[entry.kind] != entry:
        raise ValueError(f"Expected a new controller kind, got {entry.kind!r} twice")
    model = entry.settings
    if not (isinstance(model, type) and issubclass(model, ControllerSettings)) or \
            get_args(getattr(model.model_fields.get("kind"), "annotation", None)) != (entry.kind,):
        raise ValueError(f"Expected {entry.controller.__name__}.Settings, a ControllerSettings with kind: "
                         f"Literal[{entry.kind!r}], got {getattr(model, '__name__', model)}")
    _KINDS[entry.kind] = entry
    return entry


def kinds() -> dict[str, ControllerKind]:
    """Every registered controller kind, by name (the built-in ones are loaded on first use)."""
    global _loaded
    if not _loaded:
        _loaded = True
        for module in BUILTIN:
            importlib.import_module(f"{__package__}.{module}")
    # Built-in kinds in BUILTIN's order, whatever order their modules were imported in; others after.
    modules = [f"{__package__}.{module}" for module in BUILTIN]

    def rank(entry: ControllerKind) -> int:
        module = entry.controller.__module__
        return modules.index(module) if module in modules else len(modules)

    return {entry.kind: entry for entry in sorted(_KINDS.values(), key=rank)}


def kind(name: str) -> ControllerKind:
    """The registered controller kind ``name``."""
    known = kinds()
    if name not in known:
        raise ValueError(f"Expected a controller kind, one of {', '.join(map(repr, known))}, got {name!r}")
    return known[name]


_RECORDED: dict[str, Metric] = {}


def declare(found: list[Metric]) -> None:
    """Metrics of plugins not loaded here, as a results directory's manifest declares them."""
    _RECORDED.update({m.name: m for m in found})


def metrics() -> dict[str, Metric]:
    """Every metric a registered (or declared) controller may report, shared ones first, in column order."""
    declared = {m.name: m for entry in kinds().values() for m in entry.metrics}
    declared.update({name: m for name, m in _RECORDED.items() if name not in declared})
    ordered = {m.name: m for m in SHARED if m.name in declared}
    for name, metric in declared.items():
        ordered.setdefault(name, metric)
    return ordered
