"""The commands about a results directory: ``show``, ``check`` and ``compact`` (registered on
:data:`swarmctl.cli.common.app` when :mod:`swarmctl.cli.app` imports this module)."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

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
    steps, trajectories, goals: readable, their schema, their run keys, the SHA-256 of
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
    runs_only: Annotated[bool, typer.Option("--runs", help="List every run instead of summarising.")] = False,
    as_json: JsonOption = False,
) -> None:
    """Show a results directory: per variant and condition, what its runs say, with 95 % intervals.

    A condition is the values the runs recorded for the swept keys (a variant that sets a
    swept key is counted under the value it ran with). Each row gives the runs, how many
    converged (count, fraction and its Wilson interval), the mean final objective (Student's t
    interval) and its median (order-statistic interval, from 6 runs), and over the converged
    runs only the median actuation time and steps to converge (docs/statistics.md). Without
    repetitions, or with `--runs`, every run instead. With `--json`, one object on stdout: the
    rows as records, every column, NaN as null (docs/json-output.md).

    Example: `swarmctl show results/perturbation`
    """
    import pandas as pd

    from .summary_view import print_summary, read_study

    study = read_study(results_dir)
    every_run = runs_only or not study.repeated
    if as_json:
        from swarmctl.io.verify import read_dataset

        from .json_output import emit, show_document

        experiment = study.experiment if len(study.runs) else None
        emit(show_document(results_dir, experiment, "runs" if every_run else "aggregates",
                           read_dataset(results_dir, "runs") if every_run else study.summary()))
        return
    console = wide_console()
    if not every_run:
        print_summary(console, study)
        return
    runs, swept = study.runs, list(study.swept.values())
    table = Table("run_key", "variant", *swept, "status", "steps", "total_time", "initial_objective",
                  "final_objective", "wall_seconds", box=None, pad_edge=False)
    for _, row in runs.iterrows():
        table.add_row(row["run_key"], "" if pd.isna(row["variant"]) else row["variant"], *[str(row[c]) for c in swept],
                      row["status"], str(row["steps"]), _fmt(row["total_time"]), _fmt(row["initial_objective"]),
                      _fmt(row["final_objective"]), f"{row['wall_seconds']:.3f}")
    console.print(table)


def wide_console() -> Console:
    """stdout, at least 240 columns wide: a table's rows stay one line each on a pipe too."""
    return Console(highlight=False, width=max(240, out.width))


def _fmt(value) -> str:
    import pandas as pd

    if isinstance(value, float):
        return "" if pd.isna(value) else f"{value:.4g}"
    return "" if value is None or (not isinstance(value, str) and pd.isna(value)) else str(value)
