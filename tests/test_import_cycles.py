"""No two modules of swarmctl import each other (issue 18): a module that needs another's names
gets them from a third, lower one (the CLI's shared helpers live in ``cli/common.py``, not in the
``cli/app.py`` that imports the command modules).

Every import is read with ``ast`` wherever it stands (function-level imports included), as in
tests/test_layers.py. ``from P import N`` is an import of the module ``P.N`` when there is one,
else of ``P``.
"""

from __future__ import annotations

import ast
from pathlib import Path

from test_layers import MODULES, PACKAGE, module_name

#: Pairs that may import each other: the registry holds the controllers the base class registers.
ALLOWED = {frozenset({"swarmctl.control.base", "swarmctl.control.registry"})}

NAMES = {module_name(path) for path in MODULES}


def imports_of(path: Path, source: str | None = None, names: set[str] = NAMES) -> set[str]:
    """The modules of ``names`` that ``path`` (or ``source`` as if it were that file) imports, itself left out."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text() if source is None else source, str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            target = ".".join(base + ([node.module] if node.module else []))
            found |= {f"{target}.{alias.name}" if f"{target}.{alias.name}" in names else target
                      for alias in node.names}
    return (found & names) - {name}


def two_module_cycles(graph: dict[str, set[str]]) -> set[frozenset[str]]:
    return {frozenset({a, b}) for a, targets in graph.items() for b in targets if a in graph.get(b, set())}


GRAPH = {module_name(path): imports_of(path) for path in MODULES}


def test_no_two_modules_import_each_other():
    cycles = two_module_cycles(GRAPH) - ALLOWED
    assert sorted(sorted(pair) for pair in cycles) == []


def test_the_exceptions_are_still_cycles():
    """An allowed pair that no longer imports each other is dropped from the lists."""
    assert ALLOWED - two_module_cycles(GRAPH) == set()


def test_the_check_finds_a_cycle_through_a_submodule_import():
    """The test above can fail: ``from . import b`` in a and a function-level ``from .a import x`` in b
    are a cycle; ``from swarmctl.cli import common`` names the module, not the package."""
    a, b = PACKAGE / "cli" / "a.py", PACKAGE / "cli" / "b.py"
    names = NAMES | {"swarmctl.cli.a", "swarmctl.cli.b"}
    graph = {
        "swarmctl.cli.a": imports_of(a, "from . import b\nfrom swarmctl.cli import common\n", names),
        "swarmctl.cli.b": imports_of(b, "def f():\n    from .a import x\n", names),
    }
    assert graph["swarmctl.cli.a"] == {"swarmctl.cli.b", "swarmctl.cli.common"}
    assert two_module_cycles(graph) == {frozenset({"swarmctl.cli.a", "swarmctl.cli.b"})}
