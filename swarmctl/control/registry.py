"""Every controller kind, found by its spec name: settings model, factory, rules and metrics.

A controller is one module plus one registration. The module defines the controller
class, its settings model and, at the bottom, ``register(ControllerKind(...))``; its
name goes into :data:`BUILTIN` below. Everything else (the spec's ``controller``
union, its cross-field rules, the runner's factory, the runs table's metric columns,
``swarmctl schema``) is read from here. See ``docs/adding-a-controller.md``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

from .base import Controller
from .metrics import SHARED, Metric
from .settings import ControllerSettings

#: The modules of ``swarmctl.control`` that register the built-in controllers, in the
#: order of the spec's ``controller`` union.
BUILTIN = ("feedback", "lp_plan", "lp_select", "orbit", "steer", "time_optimal")


@dataclass(frozen=True)
class ControllerKind:
    """One controller kind: the spec's ``controller.kind`` value ``kind``, the ``controller``
    class (its rules are :meth:`Controller.problems`), its ``settings`` model, ``build``
    (validated settings -> a fresh controller) and the ``metrics`` its reports may hold."""

    kind: str
    controller: type[Controller]
    settings: type[ControllerSettings]
    build: Callable[[ControllerSettings], Controller]
    metrics: tuple[Metric, ...] = ()


_KINDS: dict[str, ControllerKind] = {}
_loaded = False


def register(entry: ControllerKind) -> ControllerKind:
    """Add a controller kind; its ``kind`` must be new and match its settings' ``kind`` literal."""
    if entry.kind in _KINDS and _KINDS[entry.kind] != entry:
        raise ValueError(f"Expected a new controller kind, got {entry.kind!r} twice")
    literal = entry.settings.model_fields["kind"].annotation.__args__
    if literal != (entry.kind,):
        raise ValueError(f"Expected {entry.settings.__name__}.kind to be Literal[{entry.kind!r}], got {literal}")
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


def metrics() -> dict[str, Metric]:
    """Every metric a registered controller may report, shared ones first, in column order."""
    declared = {m.name: m for entry in kinds().values() for m in entry.metrics}
    ordered = {m.name: m for m in SHARED if m.name in declared}
    for name, metric in declared.items():
        ordered.setdefault(name, metric)
    return ordered
