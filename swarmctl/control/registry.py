"""Every controller kind, found by its spec name: controller class, settings model, rules and metrics.

A controller is one module plus one registration. The module defines the controller
class with its settings model (``Settings``) and, at the bottom, ``register(ControllerKind(...))``;
a built-in one's name goes into :data:`BUILTIN` below, a plugin's import registers it
(:mod:`swarmctl.experiment.plugins`). Everything else (the spec's ``controller`` union, its
cross-field rules, the runner's factory ``controller(settings)``, the runs table's metric
columns, ``swarmctl schema``) is read from here. See ``docs/adding-a-controller.md``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from .base import Controller
from .metrics import SHARED, Metric
from .settings import ControllerSettings

#: The modules of ``swarmctl.control`` that register the built-in controllers, in the
#: order of the spec's ``controller`` union.
BUILTIN = ("feedback", "lp_plan", "lp_select", "orbit", "steer", "time_optimal")


@dataclass(frozen=True)
class ControllerKind:
    """One controller kind: the ``controller`` class (its ``name`` is the spec's ``controller.kind``,
    its rules are :meth:`Controller.problems`, ``controller(settings)`` makes a fresh one from its
    validated ``Settings``) and the ``metrics`` its reports may hold."""

    controller: type[Controller]
    metrics: tuple[Metric, ...] = ()

    @property
    def kind(self) -> str:
        return self.controller.name

    @property
    def settings(self) -> type[ControllerSettings]:
        return self.controller.Settings


_KINDS: dict[str, ControllerKind] = {}
_loaded = False


def register(entry: ControllerKind) -> ControllerKind:
    """Add a controller kind; its ``name`` must be new and be its ``Settings``' ``kind`` literal."""
    if entry.kind in _KINDS and _KINDS[entry.kind] != entry:
        raise ValueError(f"Expected a new controller kind, got {entry.kind!r} twice")
    settings = entry.settings
    valid = isinstance(settings, type) and issubclass(settings, ControllerSettings) and "kind" in settings.model_fields
    literal = getattr(settings.model_fields["kind"].annotation, "__args__", None) if valid else None
    if literal != (entry.kind,):
        raise ValueError(f"Expected {entry.controller.__name__}.Settings, a ControllerSettings with kind: "
                         f"Literal[{entry.kind!r}], got {getattr(entry.settings, '__name__', None)} (kind {literal})")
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
    """Metrics of kinds that are not loaded here: a results directory's plugins, as its manifest
    declares them, so that their columns are typed without importing the plugins' code."""
    _RECORDED.update({m.name: m for m in found})


def metrics() -> dict[str, Metric]:
    """Every metric a registered (or :func:`declare`-d) controller may report, shared ones first,
    in column order."""
    declared = {m.name: m for entry in kinds().values() for m in entry.metrics}
    declared.update({name: m for name, m in _RECORDED.items() if name not in declared})
    ordered = {m.name: m for m in SHARED if m.name in declared}
    for name, metric in declared.items():
        ordered.setdefault(name, metric)
    return ordered
