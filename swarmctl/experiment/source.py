"""A spec file as YAML with line numbers, and the error every bad input becomes.

:func:`read_yaml` keeps the line of every key, so the loader can point at it:
``FILE:LINE: KEY.PATH: expected ..., got ...``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml


class SpecError(Exception):
    """Bad input: one line per problem; the CLI prints them and exits with code 2."""

    def __init__(self, lines: list[str]):
        self.lines = lines
        super().__init__("\n".join(lines))


class LineLoader(yaml.SafeLoader):
    """SafeLoader that reads ``1e-6`` as a float (YAML 1.2), not as a string."""


_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
LineLoader.yaml_implicit_resolvers = {
    key: [(tag, rx) for tag, rx in resolvers if tag != "tag:yaml.org,2002:float"]
    for key, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
LineLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def key_of(loc: tuple) -> tuple:
    """Paths are compared as text: YAML keys may load as numbers or booleans."""
    return tuple(str(part) for part in loc)


def _lines(node: yaml.Node, path: tuple, out: dict, problems: list[str], source: str) -> None:
    """Map each key path (as text, see key_of) to its 1-based line; flag duplicate keys,
    which YAML would silently drop."""
    out[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        seen: dict[Any, int] = {}
        for key_node, value_node in node.value:
            key = key_node.value
            line = key_node.start_mark.line + 1
            if key in seen:
                where = ".".join(map(str, path + (key,)))
                problems.append(f"{source}:{line}: {where}: duplicate key (first given on line {seen[key]})")
            seen[key] = line
            _lines(value_node, path + (key,), out, problems, source)
            out[path + (key,)] = line
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _lines(item, path + (str(i),), out, problems, source)


@dataclass
class RawSpec:
    """A spec as read from a file, before validation, with where each key came from."""

    data: dict
    source: str
    lines: dict  # key path (as text) -> line in the file
    overridden: dict  # key path (as text) -> the override text that set it

    def where(self, loc: tuple) -> str:
        """``file:line`` of the deepest known prefix of ``loc``, or the override that set or created it."""
        loc = key_of(loc)
        for k in range(len(loc), 0, -1):
            prefix = loc[:k]
            if prefix in self.overridden:
                return f"override '{self.overridden[prefix]}'"
            if prefix in self.lines:
                return f"{self.source}:{self.lines[prefix]}"
            created = [text for key, text in self.overridden.items() if key[:k] == prefix]
            if created:  # the override made this section, which the file does not have
                return f"override '{created[-1]}'"
        return self.source


def read_yaml(path: str | Path) -> RawSpec:
    """Read a YAML mapping; raise SpecError for missing, non-text, malformed or empty files."""
    path = Path(path)
    source = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise SpecError([f"{source}: spec file not found"]) from None
    except IsADirectoryError:
        raise SpecError([f"{source}: expected a YAML file, got a directory"]) from None
    except OSError as exc:
        raise SpecError([f"{source}: cannot read the spec file ({exc.strerror})"]) from None
    if b"\x00" in raw:
        raise SpecError([f"{source}: expected a YAML text file, got binary data"])
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SpecError([f"{source}: expected a UTF-8 text file, got undecodable bytes at offset {exc.start}"]) from None
    try:
        node = yaml.compose(text, Loader=LineLoader)
        data = yaml.load(text, Loader=LineLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        raise SpecError([f"{source}{line}: invalid YAML: {exc.problem or exc.context}"]) from None
    except yaml.YAMLError as exc:
        raise SpecError([f"{source}: invalid YAML: {exc}"]) from None
    if data is None:
        raise SpecError([f"{source}: expected a mapping with keys experiment, swarm, goal, controller, got an empty file"])
    if not isinstance(data, dict):
        raise SpecError([f"{source}:1: expected a mapping with keys experiment, swarm, goal, controller, "
                         f"got {describe_value(data)}"])
    lines: dict = {}
    problems: list[str] = []
    _lines(node, (), lines, problems, source)
    if problems:
        raise SpecError(problems)
    return RawSpec(data, source, lines, {})


def describe_value(value: Any) -> str:
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, str):
        return repr(value)
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)
