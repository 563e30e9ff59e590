"""Reading a spec file: YAML with line numbers, Hydra-style overrides, readable errors.

Every problem becomes one line ``FILE:LINE: KEY.PATH: expected ..., got ...``; all
problems of a file are reported together, as :class:`SpecError`, and nothing is run
or written. Unknown keys get a did-you-mean suggestion.
"""

from __future__ import annotations

import copy
import difflib
import re
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from swarmctl.experiment.spec import ExperimentSpec, SpecConsistencyError, consistency_problems


class SpecError(Exception):
    """Bad input: one line per problem; the CLI prints them and exits with code 2."""

    def __init__(self, lines: list[str]):
        self.lines = lines
        super().__init__("\n".join(lines))


# --- YAML with line numbers -------------------------------------------------------


class _Loader(yaml.SafeLoader):
    """SafeLoader that reads ``1e-6`` as a float (YAML 1.2), not as a string."""


_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_Loader.yaml_implicit_resolvers = {
    key: [(tag, rx) for tag, rx in resolvers if tag != "tag:yaml.org,2002:float"]
    for key, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def _key(loc: tuple) -> tuple:
    """Paths are compared as text: YAML keys may load as numbers or booleans."""
    return tuple(str(part) for part in loc)


def _lines(node: yaml.Node, path: tuple, out: dict, problems: list[str], source: str) -> None:
    """Map each key path (as text, see _key) to its 1-based line; flag duplicate keys,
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
        loc = _key(loc)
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
        node = yaml.compose(text, Loader=_Loader)
        data = yaml.load(text, Loader=_Loader)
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
                         f"got {_describe(data)}"])
    lines: dict = {}
    problems: list[str] = []
    _lines(node, (), lines, problems, source)
    if problems:
        raise SpecError(problems)
    return RawSpec(data, source, lines, {})


# --- overrides --------------------------------------------------------------------


def parse_key(text: str, override: str) -> tuple:
    parts = text.split(".")
    if not text or any(not p for p in parts):
        raise SpecError([f"override '{override}': expected KEY.PATH=VALUE, got an empty key part"])
    return tuple(int(p) if p.isdigit() else p for p in parts)


def split_top_level(text: str) -> list[str]:
    """Split on commas outside brackets, braces and quotes: ``0,0.5,[1, 2]`` -> 3 parts."""
    parts, depth, quote, current = [], 0, None, []
    for char in text:
        if quote:
            quote = None if char == quote else quote
        elif char in "'\"":
            quote = char
        elif char in "[{(":
            depth += 1
        elif char in "]})":
            depth -= 1
        elif char == "," and depth == 0:
            parts.append("".join(current))
            current = []
            continue
        current.append(char)
    parts.append("".join(current))
    return parts


def _yaml_value(text: str, override: str) -> Any:
    try:
        return yaml.load(text, Loader=_Loader) if text.strip() else None
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise SpecError([f"override '{override}': expected a YAML value, got {text!r} ({problem})"]) from None


def set_path(data: dict, key: tuple, value: Any, label: str) -> None:
    """Set ``data[key[0]][key[1]]... = value``, creating mappings on the way; ``label`` names
    the source in errors (an override, a sweep entry)."""
    node = data
    for depth, part in enumerate(key[:-1]):
        where = ".".join(map(str, key[:depth])) or "the spec"
        if isinstance(node, dict):
            node = node.setdefault(part, {})
        elif isinstance(node, list) and isinstance(part, int) and part < len(node):
            node = node[part]
        else:
            raise SpecError([f"{label}: {where}: expected a mapping to set a key in, got {_describe(node)}"])
    last = key[-1]
    if isinstance(node, dict):
        node[last] = value
    elif isinstance(node, list) and isinstance(last, int) and last < len(node):
        node[last] = value
    else:
        where = ".".join(map(str, key[:-1])) or "the spec"
        raise SpecError([f"{label}: {where}: expected a mapping to set a key in, got {_describe(node)}"])


def apply_overrides(raw: RawSpec, overrides: list[str]) -> RawSpec:
    """Set ``key.path=value`` pairs (Hydra style); values are YAML (``0.01``, ``[1, 2]``, ``null``).

    A comma list at the top level, ``noise.thrust_sigma=0,0.05,0.1``, makes the key a
    sweep axis (``sweep: {noise.thrust_sigma: [0, 0.05, 0.1]}``), as Hydra's multirun does.
    """
    for override in overrides:
        key_text, sep, value_text = override.partition("=")
        if not sep:
            raise SpecError([f"override '{override}': expected KEY.PATH=VALUE, got no '='"])
        key = parse_key(key_text.strip(), override)
        parts = split_top_level(value_text)
        if len(parts) > 1:
            values = [_yaml_value(part, override) for part in parts]
            sweep = raw.data.setdefault("sweep", {})
            if not isinstance(sweep, dict):
                raise SpecError([f"override '{override}': sweep: expected a mapping, got {_describe(sweep)}"])
            sweep[key_text.strip()] = values
            raw.overridden[_key(("sweep", key_text.strip()))] = override
            continue
        set_path(raw.data, key, _yaml_value(value_text, override), f"override '{override}'")
        raw.overridden[_key(key)] = override
    return raw


# --- validation and the wording of errors -----------------------------------------


def _describe(value: Any) -> str:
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


def _tag(node: Any) -> Any:
    return node.get("kind", node.get("sample")) if isinstance(node, dict) else None


def _clean_loc(data: Any, loc: tuple) -> tuple:
    """Drop the union tags pydantic puts in error paths by walking the data.

    Right after a key whose value is a tagged union pydantic inserts the member's
    tag ('points', 'normal') and, for vectors, 'explicit' or 'sampler'. Only there is
    a part a tag; elsewhere the same word is a real key (the ``agent`` goal has a
    field ``agent``).
    """
    clean: list = []
    node = data
    tag_pending = False
    for part in loc:
        if (part == "explicit" and isinstance(node, list)) or (
                part == "sampler" and isinstance(node, dict) and "sample" in node):
            continue  # the tag of a Vectors union (explicit rows or a sampler mapping)
        if tag_pending and part == _tag(node):
            tag_pending = False
            continue
        if isinstance(part, str) and "[" in part:  # a union member's type name
            continue
        if isinstance(node, dict) and part in node:
            clean.append(part)
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            clean.append(part)
            node = node[part]
        else:
            clean.append(part)  # a missing or unknown key: keep it, it is the point of the error
            node = None
        tag_pending = _tag(node) is not None
    return tuple(clean)


def _model_members(annotation: Any) -> list[type[BaseModel]]:
    """All BaseModel classes inside an annotation (through Annotated, Union, Optional, list)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    members: list[type[BaseModel]] = []
    for arg in typing.get_args(annotation):
        members.extend(_model_members(arg))
    return members


def _allowed_keys(data: Any, path: tuple) -> list[str]:
    """The keys that the model at ``path`` accepts, choosing union members by their tag in the data."""
    models: list[type[BaseModel]] = [ExperimentSpec]
    node = data
    for part in path:
        if isinstance(part, int):
            node = node[part] if isinstance(node, list) and part < len(node) else None
            continue
        candidates = []
        for model in models:
            if part in model.model_fields:
                candidates.extend(_model_members(model.model_fields[part].annotation))
        node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, dict):
            tag = node.get("kind", node.get("sample"))
            tagged = [m for m in candidates if any(
                tag in typing.get_args(m.model_fields[f].annotation) for f in ("kind", "sample") if f in m.model_fields)]
            candidates = tagged or candidates
        models = candidates
    keys: list[str] = []
    for model in models:
        keys.extend(k for k in model.model_fields if k not in keys)
    return keys


def _tags(data: Any, loc: tuple, key: str) -> list[str]:
    """The values that the tag ``key`` of the union at ``loc`` accepts."""
    models: list[type[BaseModel]] = [ExperimentSpec]
    for part in loc:
        if isinstance(part, int):
            continue
        models = [m for model in models if part in model.model_fields
                  for m in _model_members(model.model_fields[part].annotation)]
    tags: list[str] = []
    for model in models:
        if key in model.model_fields:
            tags.extend(typing.get_args(model.model_fields[key].annotation))
    return tags


def _message(error: dict, raw: RawSpec) -> tuple[tuple, str]:
    """(clean key path, 'expected ..., got ...') for one pydantic error."""
    loc = _clean_loc(raw.data, tuple(error["loc"]))
    kind = error["type"]
    ctx = error.get("ctx", {})
    given = error.get("input")
    if kind == "extra_forbidden":
        allowed = _allowed_keys(raw.data, loc[:-1])
        close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        return loc, f"unknown key{hint} (expected one of: {', '.join(allowed)})"
    if kind == "missing":
        return loc, "required key is missing"
    if kind in ("union_tag_invalid", "literal_error"):
        options = ctx.get("expected_tags") or ctx.get("expected", "")
        tag = ctx.get("tag", given)
        names = re.findall(r"'([^']*)'", str(options)) or [str(options)]
        close = difflib.get_close_matches(str(tag), names, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        if kind == "union_tag_invalid":
            loc = loc + (ctx.get("discriminator", "").strip("'"),) if loc and loc[-1] != "kind" else loc
        return loc, f"expected one of {options}, got {tag!r}{hint}"
    if kind == "union_tag_not_found":
        key = str(ctx.get("discriminator", "kind")).strip("'")
        if isinstance(given, dict):
            tags = _tags(raw.data, loc, key)
            return loc + (key,), f"required key is missing (expected one of {', '.join(map(repr, tags))})"
        return loc, f"expected a mapping with key {key}, got {_describe(given)}"
    if kind == "invalid_key":
        return loc, f"expected a string key, got {_describe(given)}"
    if kind == "finite_number":
        return loc, f"expected a finite number, got {given!r}"
    if kind in ("float_type", "float_parsing"):
        return loc, f"expected a number, got {_describe(given)}"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return loc, f"expected an integer, got {_describe(given)}"
    if kind in ("bool_type", "bool_parsing"):
        return loc, f"expected true or false, got {_describe(given)}"
    if kind in ("string_type",):
        return loc, f"expected a string, got {_describe(given)}"
    if kind in ("list_type",):
        return loc, f"expected a list, got {_describe(given)}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return loc, f"expected a mapping, got {_describe(given)}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
        bound = next(iter(ctx.values()))
        return loc, f"expected a number {op} {bound}, got {given!r}"
    if kind == "too_short":
        least = ctx.get("min_length")
        return loc, f"expected at least {least} item{'' if least == 1 else 's'}, got {ctx.get('actual_length')}"
    if kind == "vectors_type":
        return loc, f"expected a list of rows or a sampler mapping such as {{sample: normal, scale: 1}}, " \
                    f"got {_describe(given)}"
    message = error["msg"]
    message = message.removeprefix("Value error, ")
    return loc, message if "got" in message else f"{message[0].lower()}{message[1:]}, got {_describe(given)}"


def _raw_consistency(data: dict) -> list[tuple[tuple, str]]:
    """Cross-field problems of a spec whose fields did not all validate (pydantic runs its
    own cross-field check only on fully valid specs); ``n`` and ``dim`` must be sound."""
    swarm = data.get("swarm", {})
    if not isinstance(swarm, dict):
        return []
    n, dim = swarm.get("n", 3), swarm.get("dim", 3)
    if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1 and dim in (2, 3)):
        return []
    return consistency_problems(n, dim, swarm, data.get("goal", {}), data.get("controller"))


def _problems(raw: RawSpec) -> tuple[ExperimentSpec | None, list[tuple[tuple, str]]]:
    """Validate; return the spec or the problems as (key path, message) pairs."""
    try:
        return ExperimentSpec.model_validate(raw.data), []
    except ValidationError as exc:
        problems: list[tuple[tuple, str]] = []
        consistency_checked = False
        for error in exc.errors():
            original = error.get("ctx", {}).get("error")
            if isinstance(original, SpecConsistencyError):
                consistency_checked = True
                problems.extend((tuple(error["loc"]) + loc, msg) for loc, msg in original.problems)
            else:
                problems.append(_message(error, raw))
        if not consistency_checked:
            reported = {loc for loc, _ in problems}
            problems.extend(p for p in _raw_consistency(raw.data) if p[0] not in reported)
        return None, problems


def _format(raw: RawSpec, problems: list[tuple[tuple, str]], prefix: tuple = ()) -> list[str]:
    return [f"{raw.where(loc)}: {'.'.join(map(str, prefix + loc)) or '(top level)'}: {msg}" for loc, msg in problems]


def _merge(base: Any, patch: Any, path: tuple = ()) -> Any:
    """A variant over the base spec: mappings merge key by key, anything else is replaced.

    Where the variant changes a mapping's ``kind`` or ``sample`` (``controller: {kind:
    random}`` over a greedy controller), the base keys that the new kind does not
    accept (``solver``) are dropped and the shared ones (``tol``, ``max_steps``) kept.
    """
    if not (isinstance(base, dict) and isinstance(patch, dict)):
        return copy.deepcopy(patch)
    merged = copy.deepcopy(base)
    for tag in ("kind", "sample"):
        if tag in patch and tag in base and patch[tag] != base[tag]:
            probe: Any = patch
            for part in reversed(path):
                probe = {part: probe}
            allowed = set(_allowed_keys(probe, path)) - {tag}
            merged = {k: v for k, v in merged.items() if k in allowed}
    for key, value in patch.items():
        merged[key] = _merge(merged[key], value, path + (key,)) if key in merged else copy.deepcopy(value)
    return merged


def _variant_raw(raw: RawSpec, name: str) -> RawSpec:
    """The merged data of one variant, with line numbers from the variant where it set a key."""
    base = {k: v for k, v in raw.data.items() if k != "variants"}
    prefix = _key(("variants", name))
    lines = {k: v for k, v in raw.lines.items() if k[:1] != ("variants",)}
    lines.update({k[2:]: v for k, v in raw.lines.items() if k[:2] == prefix and len(k) > 2})
    overridden = {k: v for k, v in raw.overridden.items() if k[:1] != ("variants",)}
    overridden.update({k[2:]: v for k, v in raw.overridden.items() if k[:2] == prefix and len(k) > 2})
    return RawSpec(_merge(base, raw.data["variants"][name]), raw.source, lines, overridden)


@dataclass(frozen=True)
class Experiment:
    """A validated spec and the runs it describes: one per variant, or the spec itself."""

    spec: ExperimentSpec
    runs: list[tuple[str | None, ExperimentSpec]]


def validate_experiment(raw: RawSpec) -> Experiment:
    """Validate a raw spec and each of its variants; raise SpecError with one line per problem."""
    spec, problems = _problems(raw)
    if problems:
        raise SpecError(_format(raw, problems))
    if not spec.variants:
        return Experiment(spec, [(None, spec)])
    lines: list[str] = []
    runs = []
    for name, patch in spec.variants.items():
        if "variants" in patch:
            lines.append(f"{raw.where(('variants', name, 'variants'))}: variants.{name}.variants: "
                         "expected no variants inside a variant, got a mapping")
            continue
        merged = _variant_raw(raw, name)
        variant, problems = _problems(merged)
        if problems:
            # Keys the variant set are named under variants.NAME; the others as in the base.
            patch_keys = _flat_keys(patch)
            for loc, msg in problems:
                text = _key(loc)
                own = any(text[: len(k)] == k or k[: len(text)] == text for k in patch_keys)
                where = raw.where(("variants", name) + loc) if own else merged.where(loc)
                lines.append(f"{where}: variants.{name}: {'.'.join(map(str, loc))}: {msg}")
            continue
        runs.append((name, variant.model_copy(update={"variants": {}})))
    if lines:
        raise SpecError(lines)
    return Experiment(spec, runs)


def _flat_keys(data: Any, path: tuple = ()) -> list[tuple]:
    """Every key path (as text) in a nested mapping."""
    keys = []
    if isinstance(data, dict):
        for key, value in data.items():
            keys.append(_key(path + (key,)))
            keys.extend(_flat_keys(value, path + (key,)))
    return keys


def validate(raw: RawSpec) -> ExperimentSpec:
    """Validate a raw spec (and its variants); raise SpecError with one line per problem."""
    return validate_experiment(raw).spec


def load_experiment(path: str | Path, overrides: list[str] | None = None) -> Experiment:
    """Read, override and validate a spec file and its variants."""
    return validate_experiment(apply_overrides(read_yaml(path), list(overrides or [])))


def load(path: str | Path, overrides: list[str] | None = None) -> ExperimentSpec:
    """Read, override and validate a spec file."""
    return validate(apply_overrides(read_yaml(path), list(overrides or [])))
