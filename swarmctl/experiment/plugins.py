"""Controllers from outside swarmctl: plugin modules, found, imported once, and named in results.

A plugin is a module whose import registers controller kinds (``register(ControllerKind(...))``,
:mod:`swarmctl.control.registry`; ``docs/adding-a-controller.md``). Two ways in:

* an installed package declares it in the entry-point group ``swarmctl.controllers``
  (a module, or an object whose import registers); every such entry point is loaded before a
  spec is validated (:func:`load_entry_points`);
* a spec names it in its top-level ``plugins`` key: ``NAME.py`` (or the package ``NAME/``)
  next to the spec first, else ``NAME`` from ``sys.path`` (:func:`load`).

A process imports each plugin once and keeps a :class:`Plugin`: its version is its
distribution's for an entry point, else ``sha256:`` of its file. The run key of a run that uses
plugins hashes their versions (:func:`used`), so a run made by other plugin code is another run
(``swarmctl run`` computes it again), and the manifest lists them. Worker processes load the
same plugins (:func:`load_recorded`) before they rebuild a run's spec.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import re
import sys
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from swarmctl.control import registry
from swarmctl.control.metrics import Metric

from . import spec as spec_module
from .source import SpecError, describe_value

#: The entry-point group of installed controller plugins.
ENTRY_POINTS = "swarmctl.controllers"

_NAME = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*")


@dataclass(frozen=True)
class Plugin:
    """A loaded plugin: its module, the version of its code, the controller kinds its import
    registered and where it came from (its file, or its entry point)."""

    module: str
    version: str
    kinds: tuple[str, ...]
    origin: str

    def manifest(self) -> dict[str, Any]:
        """What the manifest (and a worker's job) says of it, with the metrics its kinds declare."""
        metrics = {m.name: vars(m) for kind in self.kinds for m in registry.kind(kind).metrics}
        return {"module": self.module, "version": self.version, "kinds": list(self.kinds), "from": self.origin,
                "metrics": list(metrics.values())}


_LOADED: dict[str, Plugin] = {}
_entry_points_loaded = False


class PluginError(ValueError):
    """A plugin that cannot be found or imported; the message says what was expected and given."""


def _imported(load: Callable[[], object]) -> tuple[str, ...]:
    """Run ``load()`` (an import) and return the controller kinds it registered."""
    before = set(registry.kinds())
    load()
    return tuple(k for k in registry.kinds() if k not in before)


def _failure(what: str, exc: BaseException) -> PluginError:
    """``expected WHAT to import, got TYPE: first line (FILE:LINE)``, where it failed inside."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if not f.filename.startswith("<frozen")]
    where = f" ({frames[-1].filename}:{frames[-1].lineno})" if frames and not isinstance(exc, SyntaxError) else ""
    text = (str(exc).splitlines() or [""])[0]
    return PluginError(f"expected {what} to import, got {type(exc).__name__}: {text}{where}")


def load_entry_points() -> None:
    """Import every entry point of :data:`ENTRY_POINTS` (once per process); a SpecError names one
    that does not import."""
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for point in entry_points(group=ENTRY_POINTS):
        dist = point.dist
        origin = f"entry point {point.name} = {point.value} of {ENTRY_POINTS} ({dist.name if dist else 'no package'})"
        try:
            kinds = _imported(point.load)
        except Exception as exc:  # noqa: BLE001 - the plugin's own code: any error is the plugin's
            raise SpecError([str(_failure(origin, exc))]) from None
        _LOADED.setdefault(point.module, Plugin(point.module, dist.version if dist else "unknown", kinds, origin))


def _beside(name: str, folder: Path | None) -> Path | None:
    """``NAME.py`` or ``NAME/__init__.py`` in ``folder``, if there is one."""
    if folder is None or "." in name:
        return None
    for path in (folder / f"{name}.py", folder / name / "__init__.py"):
        if path.is_file():
            return path.resolve()
    return None


def _sha256(path: str | None) -> str:
    return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest() if path else "unknown"


def load(name: Any, folder: Path | None = None) -> Plugin:
    """Import the plugin module ``name`` (a spec's ``plugins`` entry): next to the spec (in
    ``folder``) first, then from ``sys.path``; once per process. PluginError if it cannot."""
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise PluginError(f"expected a module name such as my_controllers, got {describe_value(name)}")
    path = _beside(name, folder)
    known = sys.modules.get(name)
    if known is not None:
        file = getattr(known, "__file__", None)
        if path is not None and (file is None or Path(file).resolve() != path):
            raise PluginError(f"expected module {name} from {path}, got another module {name} already imported "
                              f"(from {file or 'swarmctl or Python itself'}); rename the file")
        if name not in _LOADED:  # imported before (a notebook's own import): its kinds by their module
            kinds = tuple(k for k, e in registry.kinds().items() if f"{e.controller.__module__}.".startswith(f"{name}."))
            _LOADED[name] = _registering(Plugin(name, _sha256(file), kinds, str(file)))
        return _LOADED[name]
    if path is None and importlib.util.find_spec(name.partition(".")[0]) is None:
        where = f"next to the spec ({folder.resolve()}) or " if folder is not None else ""
        raise PluginError(f"expected a module {name}.py {where}on the Python path, got none named {name!r}")

    def imports() -> None:
        if path is None:
            importlib.import_module(name)
            return
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise

    try:
        kinds = _imported(imports)
    except Exception as exc:  # noqa: BLE001 - the plugin's own code: any error is the plugin's
        raise _failure(f"module {name} ({path or 'from the Python path'})", exc) from None
    file = getattr(sys.modules[name], "__file__", None)
    _LOADED[name] = _registering(Plugin(name, _sha256(file), kinds, str(file)))
    return _LOADED[name]


def _registering(plugin: Plugin) -> Plugin:
    if not plugin.kinds:
        raise PluginError(f"expected module {plugin.module} ({plugin.origin}) to register a controller kind "
                          "(register(ControllerKind(...))), got none")
    return plugin


def load_spec_plugins(data: Any, folder: Path | None) -> list[tuple[tuple, str]]:
    """Load the entry points and the plugins a spec's raw data names (``plugins: [NAME, ...]``),
    then make the spec's ``controller`` union include their kinds; the problems, by key path."""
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
    spec_module.refresh()
    return problems


def used(spec: spec_module.ExperimentSpec) -> list[Plugin]:
    """The plugins a resolved run spec uses: those it names, and the one that registered its
    controller kind."""
    return [p for p in _LOADED.values() if p.module in spec.plugins or spec.controller.kind in p.kinds]


def declare_recorded(manifest: dict | None) -> None:
    """Type the metric columns of a results directory's plugins from its manifest, importing no
    code (``swarmctl show`` and ``compact`` of results made elsewhere)."""
    entries = (manifest or {}).get("plugins") or []
    registry.declare([Metric(m["name"], m["dtype"], m["description"]) for p in entries for m in p.get("metrics", [])
                      if isinstance(m, dict) and m.get("dtype") in ("string", "int64", "float64")])


def load_recorded(entries: list[dict]) -> None:
    """In a worker: load the plugins a job lists (:meth:`Plugin.manifest`), the entry points as
    installed, the others from their file's folder; a PluginError if one's code is not the one
    planned with (its file changed since)."""
    load_entry_points()
    for entry in entries:
        if entry["from"].startswith("entry point"):
            continue
        path = Path(entry["from"])
        plugin = load(entry["module"], path.parent.parent if path.name == "__init__.py" else path.parent)
        if plugin.version != entry["version"]:
            raise PluginError(f"expected plugin {plugin.module} at version {entry['version']} (as planned), got "
                              f"{plugin.version}: its file changed; run again")
    spec_module.refresh()
