"""A results directory as Python objects: ``swarmctl.io.load("results/greedy")``.

The documented way to read what ``swarmctl run`` wrote (the layout is in
:mod:`swarmctl.io.store`, the columns in ``docs/data-dictionary.md``): the datasets as
pandas DataFrames, the manifest and the history. Only swarmctl's own files are read
(``DATASET/part-00000.parquet``, never the folder) and each is checked against
``checksums.json`` first, so a damaged file raises instead of being half read.

    >>> results = swarmctl.io.load("results/perturbation")
    >>> results.runs.groupby("variant")["converged"].mean()
    >>> results.steps_of(results.runs.run_key.iloc[0])
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from swarmctl.core.errors import SwarmctlError
from swarmctl.io.manifest import HISTORY, HistoryError, read_history
from swarmctl.io.places import NotOwn
from swarmctl.io.store import Damaged, Refused, ResultsDir
from swarmctl.io.verify import read_dataset


class ResultsError(SwarmctlError, ValueError):
    """A results directory that is missing, damaged, or lacks what is asked of it."""


@dataclass
class LoadedResults:
    """One results directory: ``runs``, ``steps``, ``trajectories``, ``goals`` and ``agents`` (DataFrames;
    None for a dataset the runs did not write), ``manifest`` (the plan and its provenance)
    and ``history`` (one dict per ``swarmctl run`` on the directory)."""

    path: Path
    manifest: dict
    runs: pd.DataFrame
    steps: pd.DataFrame
    trajectories: pd.DataFrame | None
    goals: pd.DataFrame | None = None
    history: list[dict] = field(default_factory=list)
    agents: pd.DataFrame | None = None

    @classmethod
    def load(cls, path: str | Path):
        path = Path(path)
        try:
            manifest = ResultsDir(path).manifest()
            tables = {name: read_dataset(path, name) for name in ("runs", "steps", "trajectories", "goals", "agents")}
            history = read_history(path / HISTORY)
        except (Refused, Damaged, NotOwn, HistoryError) as exc:
            raise ResultsError(str(exc)) from None
        runs, steps = tables.pop("runs"), tables.pop("steps")
        if manifest is None or runs is None or steps is None:
            raise ResultsError(f"Expected a results directory with manifest.json, runs/ and steps/, got {path}")
        order = {"trajectories": ["run_key", "step", "agent"], "goals": ["run_key", "marker"],
                 "agents": ["run_key", "agent"]}
        more = {name: None if table is None else table.to_pandas().sort_values(order[name], kind="stable")
                for name, table in tables.items()}
        return cls(path, manifest, runs.to_pandas(), steps.to_pandas().sort_values(["run_key", "step"], kind="stable"),
                   more["trajectories"], more["goals"], history, more["agents"])

    @property
    def experiment(self) -> str:
        return self.manifest.get("experiment", self.path.name)

    def steps_of(self, run_key: str) -> pd.DataFrame:
        """The steps of one run, in order."""
        return self.steps[self.steps["run_key"] == run_key]

    def trajectory_of(self, run_key: str) -> pd.DataFrame | None:
        """The recorded frames of one run, by step and agent (None without trajectories)."""
        return None if self.trajectories is None else self.trajectories[self.trajectories["run_key"] == run_key]


def load(path: str | Path) -> LoadedResults:
    """Read a results directory (see the module docstring); :class:`ResultsError` if it is
    not one or is damaged (``swarmctl check DIR`` says what is wrong)."""
    return LoadedResults.load(path)
