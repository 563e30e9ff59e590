"""Shared test setup.

The helpers the test modules share (the in-process CLI, one simulator run, the reference
problems) are plain functions in tests/helpers.py, imported as ``from helpers import ...``.
This file puts tests/ on ``sys.path`` so that import works whatever ``--import-mode`` pytest
runs with (the default ``prepend`` mode already does it for a rootdir without ``__init__.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

TESTS = str(Path(__file__).resolve().parent)
if TESTS not in sys.path:
    sys.path.insert(0, TESTS)


@pytest.fixture
def built_cvxpy_problems(monkeypatch):
    """Every ``cvxpy.Problem`` built while the test runs, in order (with the compiled-problem cache cleared)."""
    import cvxpy as cp

    from swarmctl.control import compiled

    compiled.clear()
    built = []

    class Counting(cp.Problem):
        def __init__(self, *args, **kwargs):
            built.append(self)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(cp, "Problem", Counting)
    return built
