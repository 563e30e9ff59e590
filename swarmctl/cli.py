"""The ``swarmctl`` command line: one small function per command, no logic of its own.

Exit codes: 0 everything ran, 1 a run failed (recorded as ``failed``), 2 bad input.
"""

from __future__ import annotations

import json
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.table import Table

from .specfile import SpecError, load

app = typer.Typer(
    name="swarmctl",
    help="Experiments in broadcast control of self-propelled micro-robot swarms.\n\n"
    "Example: `swarmctl run experiments/greedy.yaml controller.tol=0.01`, then "
    "`swarmctl show results/greedy` and `rerun results/greedy/recordings/*.rrd`.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",
)
out = Console(highlight=False, soft_wrap=True)
err = Console(stderr=True, highlight=False, soft_wrap=True)

Overrides = Annotated[
    Optional[list[str]],
    typer.Argument(help="Hydra-style overrides KEY.PATH=VALUE, e.g. `controller.tol=0.01 swarm.n=4`.",
                   show_default=False),
]


def _bad_input(lines: list[str]) -> None:
    for line in lines:
        err.print(f"error: {line}", markup=False, soft_wrap=True)
    raise typer.Exit(2)


class _Progress:
    """A progress bar that appears only once a run has taken more than a second."""

    def __init__(self, total: int, label: str, enabled: bool):
        self.total, self.label, self.enabled = total, label, enabled
        self.start = time.perf_counter()
        self.bar = None

    def __call__(self, step: int, objective: float) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            if time.perf_counter() - self.start < 1.0:
                return
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                TextColumn("V = {task.fields[objective]:.3g}"), TimeElapsedColumn(),
                                console=err, transient=True)
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=self.total, objective=objective)
        self.bar.update(self.task, completed=step, objective=objective)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


@app.command()
def run(
    spec_path: Annotated[Path, typer.Argument(metavar="SPEC", help="Experiment spec (YAML).", show_default=False)],
    overrides: Overrides = None,
    out_dir: Annotated[Optional[Path], typer.Option("--out", help="Output directory [default: results/EXPERIMENT].",
                                                    show_default=False)] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace results of a different spec in the output "
                                                         "directory.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing but errors.")] = False,
) -> None:
    """Run an experiment and write its tables, recordings and manifest.

    Examples:

        swarmctl run experiments/greedy.yaml

        swarmctl run experiments/greedy.yaml controller.tol=0.01 swarm.n=4 --out results/try

    Outputs: `runs.parquet`, `steps.parquet`, `trajectories.parquet`, `manifest.json` and
    `recordings/RUN_KEY.rrd` (open with `rerun FILE.rrd`).
    """
    from .runner import OutputConflict, check_target, execute, run_key, write_outputs
    from .specfile import load_experiment

    try:
        experiment = load_experiment(spec_path, overrides)
    except SpecError as exc:
        _bad_input(exc.lines)
    spec = experiment.spec
    target = out_dir if out_dir is not None else Path("results") / spec.experiment
    if target.exists() and not target.is_dir():
        _bad_input([f"--out: expected a directory, got the file {target}"])
    try:
        check_target(target, spec, force)
    except OutputConflict as exc:
        _bad_input([str(exc)])
    started_at = datetime.now(timezone.utc)
    outcomes = []
    for variant, run_spec in experiment.runs:
        label = f"{spec.experiment}{f' [{variant}]' if variant else ''}"
        progress = _Progress(run_spec.controller.max_steps, f"{label} {run_key(run_spec)[:8]}", enabled=not quiet)
        try:
            outcome = execute(run_spec, on_step=progress, variant=variant)
        finally:
            progress.close()
        outcomes.append(outcome)
        if not quiet:
            _summarize(label, outcome)
    write_outputs(target, spec, outcomes, source=str(spec_path), overrides=list(overrides or []),
                  started_at=started_at)
    recorded = [o for o in outcomes if o.result is not None and o.spec.record.rerun]
    if not quiet:
        out.print(f"wrote {target}/ (runs.parquet, steps.parquet"
                  f"{', trajectories.parquet' if any(o.spec.record.trajectories for o in outcomes) else ''}, "
                  f"manifest.json{', recordings/' if recorded else ''})", markup=False)
        if recorded:
            shown = target / "recordings" / (recorded[0].key + ".rrd") if len(recorded) == 1 \
                else target / "recordings" / "*.rrd"
            out.print(f"view: rerun {shown}", markup=False)
    failed = [o for o in outcomes if o.status == "failed"]
    for outcome in failed:
        err.print(f"error: run {outcome.key} failed: {outcome.message} (traceback in runs.parquet, column error)",
                  markup=False)
    if failed:
        raise typer.Exit(1)


def _summarize(label: str, outcome) -> None:
    if outcome.result is not None:
        r = outcome.result
        out.print(f"{label} run {outcome.key}: {outcome.status} after {r.steps} steps, "
                  f"actuation time {r.total_time:.6g}, objective {r.initial_objective:.6g} -> "
                  f"{r.final_objective:.6g} ({outcome.wall_seconds:.3f} s)", markup=False)
    out.print(f"  {outcome.message}", markup=False)


@app.command()
def validate(
    spec_path: Annotated[Path, typer.Argument(metavar="SPEC", help="Experiment spec (YAML).", show_default=False)],
    overrides: Overrides = None,
) -> None:
    """Check a spec (and overrides) without running it; exit 2 with one line per problem.

    Example: `swarmctl validate experiments/greedy.yaml swarm.n=4`
    """
    try:
        spec = load(spec_path, overrides)
    except SpecError as exc:
        _bad_input(exc.lines)
    out.print(f"{spec_path}: valid (experiment {spec.experiment}, spec hash {spec.spec_hash()})", markup=False)


@app.command()
def analyze(
    spec_path: Annotated[Path, typer.Argument(metavar="SPEC", help="Experiment spec (YAML).", show_default=False)],
    overrides: Overrides = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the report as JSON.")] = False,
) -> None:
    """Controllability of a spec's swarm and goal, from its initial state (nothing is run).

    Reports the rank of R_v (eq. 14) and the controllable position DOF (at most 9 in
    space), the number of goal equations, the least objective any command can reach
    (0 when the goal is reachable), the four-agent meeting point of eq. (26), the
    fastest meeting time of two agents, and all pairwise meeting points of a planar
    swarm (Fig. 2).

    Example: `swarmctl analyze experiments/meet_mean.yaml`
    """
    from .controllability import analyze as analyze_swarm
    from .runner import build
    from .specfile import load_experiment

    try:
        experiment = load_experiment(spec_path, overrides)
    except SpecError as exc:
        _bad_input(exc.lines)
    reports = {}
    for variant, run_spec in experiment.runs:
        problem = build(run_spec)
        reports[variant or experiment.spec.experiment] = analyze_swarm(problem.state, problem.goal)
    if as_json:
        sys.stdout.write(json.dumps(reports, indent=2) + "\n")
        return
    for name, report in reports.items():
        out.print(f"{name}: {report['n_agents']} agents in {report['dim']}D", markup=False)
        out.print(f"  rank of R_v (eq. 14): {report['rv_rank']}; controllable position DOF: "
                  f"{report['controllable_dof']}; goal equations: {report['goal_equations']}", markup=False)
        verdict = "reachable" if report["reachable"] else "not reachable by any command sequence"
        out.print(f"  objective {report['objective']:.6g}; least reachable objective {report['objective_floor']:.6g} "
                  f"({verdict})", markup=False)
        if "meeting_point" in report:
            out.print(f"  four-agent meeting point (eq. 26): {report['meeting_point']}", markup=False)
        for key in ("meeting_point_error", "meeting_error"):
            if key in report:
                out.print(f"  {report[key]}", markup=False)
        if "fastest_meeting_time" in report:
            out.print(f"  fastest meeting time |x1 - x2| / |v1 - v2|: {report['fastest_meeting_time']:.6g}",
                      markup=False)
        for m in report.get("pairwise_meetings", []):
            out.print(f"  agents {m['i']} and {m['j']} meet at ({m['x']:.6g}, {m['y']:.6g}) "
                      f"after {m['time']:.6g} at the earliest", markup=False)


@app.command()
def schema(
    output: Annotated[Optional[Path], typer.Option("--out", help="Write to this file instead of stdout.")] = None,
) -> None:
    """Print the JSON Schema of experiment specs (for editor completion and checks).

    Example: `swarmctl schema --out swarmctl.schema.json`
    """
    from .spec import ExperimentSpec

    text = json.dumps(ExperimentSpec.model_json_schema(), indent=2) + "\n"
    if output is None:
        sys.stdout.write(text)
    else:
        from .record.atomic import write_bytes

        write_bytes(output, text.encode())


@app.command("list")
def list_specs(
    directory: Annotated[Path, typer.Argument(help="Directory of specs.")] = Path("experiments"),
) -> None:
    """List the specs in a directory (default `experiments/`) with their descriptions.

    Example: `swarmctl list experiments`
    """
    if not directory.is_dir():
        _bad_input([f"DIRECTORY: expected a directory of specs, got {directory} (not found)"])
    table = Table(box=None, pad_edge=False)
    table.add_column("spec", no_wrap=True)
    table.add_column("experiment", no_wrap=True)
    table.add_column("description")
    for path in sorted(directory.rglob("*.yaml")):
        try:
            spec = load(path)
            table.add_row(str(path), spec.experiment, spec.description)
        except SpecError as exc:
            table.add_row(str(path), "[red]invalid[/red]", exc.lines[0])
    out.print(table)


@app.command()
def show(
    results_dir: Annotated[Path, typer.Argument(metavar="RESULTS_DIR", help="A results directory.",
                                                show_default=False)],
) -> None:
    """Show the runs table of a results directory.

    Example: `swarmctl show results/greedy`
    """
    import pandas as pd

    path = results_dir / "runs.parquet"
    if not path.is_file():
        _bad_input([f"RESULTS_DIR: expected a directory with runs.parquet, got {results_dir}"])
    runs = pd.read_parquet(path)
    table = Table("run_key", "variant", "status", "steps", "total_time", "initial_objective", "final_objective",
                  "wall_seconds", box=None, pad_edge=False)
    for row in runs.itertuples():
        variant = "" if pd.isna(row.variant) else row.variant
        table.add_row(row.run_key, variant, row.status, str(row.steps), f"{row.total_time:.6g}",
                      f"{row.initial_objective:.6g}", f"{row.final_objective:.6g}", f"{row.wall_seconds:.3f}")
    Console(highlight=False, width=max(160, out.width)).print(table)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
