"""The manifest: what was run, by which code, where and when (JSON)."""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from swarmctl import __version__
from swarmctl.io.atomic import write_bytes

KEY_PACKAGES = ("numpy", "scipy", "cvxpy", "rerun-sdk", "pandas", "pyarrow", "pydantic", "pyyaml", "typer",
                "dask", "distributed")


def package_versions() -> dict[str, str | None]:
    versions: dict[str, str | None] = {}
    for name in KEY_PACKAGES:
        try:
            versions[name] = version(name)
        except PackageNotFoundError:
            versions[name] = None
    return versions


def git_commit() -> dict[str, object] | None:
    """The commit of the swarmctl source tree (and whether it has local changes), if it is a git checkout."""
    source = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(["git", "-C", str(source), "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(source), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": bool(dirty)}


def environment(*, source: str, overrides: list[str], executor: str) -> dict:
    """The run-independent part of a manifest: what code ran where, and how it was asked."""
    return {
        "spec_source": source,
        "overrides": overrides,
        "executor": executor,
        "swarmctl_version": __version__,
        "git": git_commit(),
        "python": sys.version.split()[0],
        "packages": package_versions(),
        "host": platform.node(),
        "platform": platform.platform(),
    }


def write_manifest(path: str | Path, manifest: dict) -> None:
    write_bytes(path, (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode())
