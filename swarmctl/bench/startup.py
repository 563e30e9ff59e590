"""Start-up time of the command line, as subprocesses, against a bare ``python -c pass``.

Each command runs with this process's interpreter and this checkout first on
``PYTHONPATH``, from the checkout's root; the bare interpreter is measured in the
same loop, so the ratio says how much the command adds to Python's own start.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from .paths import ROOT
from .table import Row
from .timing import paired


def _swarmctl() -> list[str]:
    """The installed console script beside the interpreter, else ``python -m swarmctl.cli``."""
    script = Path(sys.executable).with_name("swarmctl")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "swarmctl.cli"]


def commands(quick: bool) -> list[tuple[str, list[str]]]:
    """(label, argv) of each command measured."""
    found = [
        ("swarmctl --help", [*_swarmctl(), "--help"]),
        ("swarmctl validate greedy", [*_swarmctl(), "validate", "greedy"]),
        ('python -c "import swarmctl.cli"', [sys.executable, "-c", "import swarmctl.cli"]),
    ]
    if not quick:  # what the first LP or SDP of a process pays
        found.append(('python -c "import cvxpy"', [sys.executable, "-c", "import cvxpy"]))
    return found


def timed_run(argv: list[str], env: dict[str, str]) -> float:
    """Wall seconds of one subprocess, which must exit 0."""
    start = time.perf_counter()
    done = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"startup benchmark: expected {' '.join(argv)} to exit 0, got {done.returncode}: {last}")
    return seconds


def run(quick: bool, progress: Callable[[str], None]) -> list[Row]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    bare = [sys.executable, "-c", "pass"]
    repeats = 1 if quick else 7
    if not quick:
        timed_run(bare, env)  # the interpreter's files into the page cache
    rows = []
    for label, argv in commands(quick):
        progress(f"startup {label}: {repeats} repeats")
        if not quick:
            timed_run(argv, env)  # likewise for the package's files and the compiled bytecode
        timed = paired(functools.partial(timed_run, argv, env), functools.partial(timed_run, bare, env), repeats)
        rows.append(Row("startup", label, "s", timed.median(), timed.reference_median(), "python -c pass",
                        timed.ratio(), timed.repeats, f"fastest {min(timed.value):.3g} s"))
    return rows

