"""Shared test setup.

The helpers the test modules share (the in-process CLI, one simulator run, the reference
problems) are plain functions in tests/helpers.py, imported as ``from helpers import ...``.
This file puts tests/ on ``sys.path`` so that import works whatever ``--import-mode`` pytest
runs with (the default ``prepend`` mode already does it for a rootdir without ``__init__.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

TESTS = str(Path(__file__).resolve().parent)
if TESTS not in sys.path:
    sys.path.insert(0, TESTS)
