"""What changed between two specs, in words: the key paths whose values differ, old -> new.

``swarmctl run`` refuses an output directory that holds results of another spec; the refusal
names what differs (``controller.max_steps: 300 -> 301``), not only the two spec hashes.
"""

from __future__ import annotations

import json
from typing import Any

from swarmctl.io.records import UNHASHED

from .source import shown

_ABSENT = object()


def _text(value: Any) -> str:
    return "(absent)" if value is _ABSENT else shown(json.dumps(value), 40)


def differences(old: dict, new: dict) -> list[tuple[str, Any, Any]]:
    """``(KEY.PATH, OLD, NEW)`` for every leaf that differs between two specs (dumps or raw YAML data;
    mappings compared key by key, anything else whole; a missing key is ``ABSENT``), the unhashed
    keys left out, in key order."""
    found: list[tuple[str, Any, Any]] = []

    def walk(a: Any, b: Any, path: str) -> None:
        if isinstance(a, dict) and isinstance(b, dict):
            for key in sorted(set(a) | set(b), key=str):
                if not path and key in UNHASHED:
                    continue
                walk(a.get(key, _ABSENT), b.get(key, _ABSENT), f"{path}.{key}" if path else str(key))
        elif a != b or type(a) is not type(b):
            found.append((path, a, b))

    walk(old, new, "")
    return found


#: What :func:`differences` gives for a key one side does not have.
ABSENT = _ABSENT


def changed_keys(old: dict, new: dict) -> list[str]:
    """``KEY.PATH: OLD -> NEW`` for every leaf that differs between two spec dumps, in key order."""
    return [f"{shown(path)}: {_text(a)} -> {_text(b)}" for path, a, b in differences(old, new)]


def describe_changes(old: Any, new: dict, limit: int = 5) -> str:
    """The first ``limit`` changed keys, joined (``""`` when ``old`` is no spec dump or nothing
    differs key by key)."""
    if not isinstance(old, dict):
        return ""
    found = changed_keys(old, new)
    more = f", and {len(found) - limit} more" if len(found) > limit else ""
    return ", ".join(found[:limit]) + more
