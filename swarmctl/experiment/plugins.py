"""Controllers from outside swarmctl (docs/adding-a-controller.md): modules whose import registers
controller kinds, from the entry-point group ``swarmctl.controllers`` (all, before any spec is
validated) or named in a spec's ``plugins`` key (next to the spec first, then on ``sys.path``).
A process imports each once; workers import them again from the job. A run's key hashes the
versions of the plugins it uses, and the manifest lists them as :func:`load` records them.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import re
import sys
import traceback
from collections.abc import Callable
from dataclasses import asdict
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from swarmctl.control import registry
from swarmctl.control.metrics import Metric
from swarmctl.core.errors import SwarmctlError

from . import spec as spec_module
from .source import SpecError, describe_value

ENTRY_POINTS = "swarmctl.controllers"
_NAME = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*")
#: Module -> its record: module, version (a distribution's, else ``sha256:`` of its file), the kinds
#: its import registered, its origin (its file, or its entry point) and its kinds' metrics.
_LOADED: dict[str, dict[str, Any]] = {}
_entry_points_loaded = False


class PluginError(SwarmctlError, ValueError):
    """A plugin that cannot be found or imported; the message says what was expected and given."""


def _load(module: str, origin: str, load: Callable[[], object], version: str | None = None) -> dict[str, Any]:
    """Run the import ``load()`` and record what it registered; a PluginError says where it failed."""
    before = set(registry.kinds())
    try:
        load()
    except Exception as exc:  # noqa: BLE001 - the plugin's own code: whatever it raises is its error
        frames = [f for f in traceback.extract_tb(exc.__traceback__) if not f.filename.startswith("<frozen")]
        where = f" ({frames[-1].filename}:{frames[-1].lineno})" if frames and not isinstance(exc, SyntaxError) else ""
        text = (str(exc).splitlines() or [""])[0]
        raise PluginError(f"expected {origin} to import, got {type(exc).__name__}: {text}{where}") from None
    # What it registered, or (imported before, by a notebook) what its classes are.
    kinds = [k for k in registry.kinds() if k not in before] or [
        k for k, e in registry.kinds().items() if f"{e.controller.__module__}.".startswith(f"{module}.")]
    metrics = {m.name: asdict(m) for kind in kinds for m in registry.kind(kind).metrics}
    return {"module": module, "version": version, "kinds": kinds, "origin": origin, "metrics": list(metrics.values())}


def load_entry_points() -> None:
    """Import every entry point of :data:`ENTRY_POINTS`, once per process; SpecError for one that fails."""
    global _entry_points_loaded
    for point in [] if _entry_points_loaded else entry_points(group=ENTRY_POINTS):
        origin = f"entry point {point.name} = {point.value} of {ENTRY_POINTS} ({getattr(point.dist, 'name', None)})"
        try:
            record = _load(point.module, origin, point.load, getattr(point.dist, "version", None))
            _LOADED.setdefault(point.module, record)
        except PluginError as exc:
            raise SpecError([str(exc)]) from None
    _entry_points_loaded = True


def load(name: Any, folder: Path | None = None) -> dict[str, Any]:
    """Import the plugin module ``name`` from ``folder`` (the spec's) first, then from ``sys.path``,
    once per process; a PluginError if it is not found, fails or registers no controller kind."""
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise PluginError(f"expected a module name such as my_controllers, got {describe_value(name)}")
    if name not in _LOADED:
        first = [str(folder.resolve())] if folder is not None else []
        sys.path[:0] = first  # how the spec's folder is searched first
        try:
            importlib.invalidate_caches()  # a file written since the folder was last listed
            found = sys.modules.get(name) or importlib.util.find_spec(name.partition(".")[0])
            if found is None:
                where = f"next to the spec ({first[0]}) or " if first else ""
                raise PluginError(f"expected a module {name}.py {where}on the Python path, got none named {name!r}")
            source = getattr(found, "origin", None) or getattr(found, "__file__", None)
            record = _load(name, f"module {name} ({source})", lambda: importlib.import_module(name))
        finally:
            for entry in first:
                sys.path.remove(entry)
        file = getattr(sys.modules[name], "__file__", None)
        if not record["kinds"] or not file:
            raise PluginError(f"expected module {name} to register a controller kind (register(ControllerKind(...)) "
                              f"at its import), got none from {file}")
        _LOADED[name] = {**record, "version": "sha256:" + hashlib.sha256(Path(file).read_bytes()).hexdigest(),
                         "origin": file}
    return _LOADED[name]


def load_spec_plugins(data: Any, folder: Path | None) -> list[tuple[tuple, str]]:
    """Import the entry points and the plugins a spec's raw data names, then let its ``controller``
    union take their kinds; the problems by key path (``plugins.0``)."""
    loaded = len(_LOADED)
    load_entry_points()
    names = data.get("plugins", []) if isinstance(data, dict) else []
    if not isinstance(names, list):
        return [(("plugins",), f"expected a list of module names, got {describe_value(names)}")]
    problems: list[tuple[tuple, str]] = []
    for i, name in enumerate(names):
        try:
            load(name, folder)
        except PluginError as exc:
            problems.append((("plugins", i), str(exc)))
    if len(_LOADED) != loaded:
        spec_module.refresh()
    return problems


def used(spec: spec_module.ExperimentSpec) -> list[dict[str, Any]]:
    """The plugins a resolved run spec uses: those it names, and the one that registered its kind."""
    return [p for p in _LOADED.values() if p["module"] in spec.plugins or spec.controller.kind in p["kinds"]]


def load_recorded(records: list[dict[str, Any]]) -> None:
    """In a worker: import a job's plugins (entry points as installed, the others from their file's
    folder); a PluginError if one's file changed since the runs were planned."""
    load_entry_points()
    for planned in records:
        if not planned["origin"].startswith("entry point"):
            file = Path(planned["origin"])
            found = load(planned["module"], file.parents[planned["module"].count(".") + (file.name == "__init__.py")])
            if found["version"] != planned["version"]:
                raise PluginError(f"expected plugin {found['module']} at version {planned['version']} (as planned), "
                                  f"got {found['version']}: its file changed; run again")
    spec_module.refresh()


def declare_recorded(manifest: dict | None) -> None:
    """Type the metric columns of a results directory's plugins from its manifest, importing no code."""
    registry.declare([Metric(m["name"], m["dtype"], m["description"]) for p in (manifest or {}).get("plugins", [])
                      for m in p.get("metrics", []) if m.get("dtype") in ("string", "int64", "float64")])
