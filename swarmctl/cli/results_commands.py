"""The commands about a results directory: ``show``, ``check`` and ``compact`` (registered on
:data:`swarmctl.cli.common.app` when :mod:`swarmctl.cli.app` imports this module)."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from swarmctl.core.errors import SwarmctlError

from .common import JsonOption, ResultsArg, app, out


@app.command()
def compact(results_dir: ResultsArg) -> None:
    """Rebuild the datasets of a results directory from its run records (after a crash).

    `swarmctl run` compacts at its end; this is for a sweep that was killed before.

    Example: `swarmctl compact results/perturbation`
    """
    from swarmctl.experiment.campaign import compact_results

    done, planned = compact_results(results_dir)
    out.print(f"compacted {done} of {planned} runs in {results_dir}", markup=False)


@app.command()
def check(results_dir: ResultsArg, as_json: JsonOption = False) -> None:
    """Verify a results directory against its manifest: every run record, every dataset (runs,
    steps, trajectories, goals, agents: readable, their schema, their run keys, the SHA-256 of
    `checksums.json`) and no file of another program in a dataset folder.

    Exit 1 with one line per problem (its path and what to do), 0 with a one-line summary.
    With `--json`, one object on stdout instead, its problems and counts (docs/json-output.md),
    with the same exit code.

    Example: `swarmctl check results/perturbation`
    """
    from swarmctl.io.store import Damaged
    from swarmctl.io.verify import check_results

    result = check_results(results_dir)
    if as_json:
        from .json_output import check_document, emit

        emit(check_document(result))
        if result.problems:
            raise typer.Exit(1)
        return
    if result.problems:
        raise Damaged(result.lines)
    out.print(result.summary, markup=False)


@app.command()
def show(
    results_dir: ResultsArg,
    runs_only: Annotated[bool, typer.Option("--runs", help="List every run instead of aggregating.")] = False,
    as_json: JsonOption = False,
) -> None:
    """Show a results directory: its runs, or per grid point and variant, aggregates over repetitions.

    With repetitions, each row gives the number of runs, how many converged (count and
    fraction), and the mean, sample standard deviation (ddof = 1, as in the paper's
    figures) and 5/50/95 % quantiles of the final objective, plus the mean and standard
    deviation of the actuation time and the steps. With `--json`, one object on stdout: the
    rows as records, every column, NaN as null (docs/json-output.md).

    Example: `swarmctl show results/perturbation`
    """
    import pandas as pd

    from swarmctl.experiment.aggregate import aggregate, group_columns
    from swarmctl.experiment.plugins import declare_recorded
    from swarmctl.io.store import ResultsDir
    from swarmctl.io.verify import read_dataset

    dataset = read_dataset(results_dir, "runs")
    if dataset is None:  # read_dataset refuses a directory without runs: never None for it
        raise SwarmctlError(f"RESULTS_DIR: expected a results directory with a runs dataset, got {results_dir}")
    read_dataset(results_dir, "steps", columns=["run_key"])  # what the runs summarise: damage is exit 1
    declare_recorded(ResultsDir(results_dir).manifest())  # plugins' metrics are no swept parameters
    runs = dataset.to_pandas()
    every_run = runs_only or runs["repetition"].max() == 0
    if as_json:
        from .json_output import emit, show_document

        experiment = runs["experiment"].iloc[0] if len(runs) else None
        emit(show_document(results_dir, experiment, "runs" if every_run else "aggregates",
                           dataset if every_run else aggregate(runs)))
        return
    console = Console(highlight=False, width=max(240, out.width))
    if every_run:
        table = Table("run_key", "variant", *group_columns(runs, with_variant=False), "status", "steps",
                      "total_time", "initial_objective", "final_objective", "wall_seconds", box=None, pad_edge=False)
        for _, row in runs.iterrows():
            params = [str(row[c]) for c in group_columns(runs, with_variant=False)]
            table.add_row(row["run_key"], "" if pd.isna(row["variant"]) else row["variant"], *params, row["status"],
                          str(row["steps"]), _fmt(row["total_time"]), _fmt(row["initial_objective"]),
                          _fmt(row["final_objective"]), f"{row['wall_seconds']:.3f}")
    else:
        summary = aggregate(runs)
        table = Table(*summary.columns, box=None, pad_edge=False)
        for _, row in summary.iterrows():
            table.add_row(*[_fmt(v) for v in row])
    console.print(table)


def _fmt(value) -> str:
    import pandas as pd

    if isinstance(value, float):
        return "" if pd.isna(value) else f"{value:.4g}"
    return "" if value is None or (not isinstance(value, str) and pd.isna(value)) else str(value)

