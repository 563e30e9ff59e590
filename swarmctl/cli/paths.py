"""Output directories named on the command line: refused, with the reason, before any work.

Options take the raw text (an empty ``--out ''`` would otherwise become ``.``, the
current directory) and :func:`output_dir` checks it without creating anything;
:func:`create_output_dir` makes it, turning the operating system's refusal (a read-only
filesystem, ``/proc``) into the same one-line error.
"""

from __future__ import annotations

import os
from pathlib import Path

from swarmctl.core.errors import SwarmctlError
from swarmctl.io.places import check_name

#: Characters no output path may hold: they would break the one-line messages, the history and the
#: commands swarmctl prints to resume (a newline, a tab, any control character).
_CONTROL = {chr(c) for c in range(32)} | {"\x7f"}


def output_dir(text: str | None, default: Path, option: str = "--out") -> Path:
    """The directory named by ``text`` (or ``default``), checked as far as it exists."""
    if text is None:
        path = default
    elif not text.strip():
        raise SwarmctlError(f"{option}: expected a directory path, got {text!r}")
    elif _CONTROL & set(text):
        raise SwarmctlError(f"{option}: expected a directory path without control characters (newline, tab, NUL), "
                            f"got {text[:60]!r}")
    else:
        path = Path(text)
    check_name(path, option)
    if path.exists() and not path.is_dir():
        raise SwarmctlError(f"{option}: expected a directory, got the file {path}")
    ancestor = path
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if ancestor != path and not ancestor.is_dir():
        raise SwarmctlError(f"{option}: expected a directory path, got {path} (its parent {ancestor} is a file)")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise SwarmctlError(f"{option}: expected a writable directory, got {path} ({ancestor} is not writable)")
    return path


def create_output_dir(path: Path, option: str = "--out") -> None:
    """Create ``path`` (and its parents) or raise a ``SwarmctlError`` saying why not."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".swarmctl-write-test-{os.getpid()}"
        probe.touch()
        probe.unlink()
    except OSError as exc:
        raise SwarmctlError(f"{option}: expected a writable directory, got {path} ({exc.strerror or exc})") from None
