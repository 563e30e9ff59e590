"""``swarmctl view``: the recordings of a results directory in one viewer, or in one ``.rrd``;
registered on :data:`swarmctl.cli.common.app` (docs/recordings.md)."""

from __future__ import annotations

import os
import subprocess
import tempfile
from pathlib import Path
from typing import Annotated

import typer

from swarmctl.core.errors import SwarmctlError

from .common import app, err, out


@app.command()
def view(
    results_dir: Annotated[Path, typer.Argument(help="A results directory (what `swarmctl run` wrote).",
                                                metavar="RESULTS_DIR")],
    variant: Annotated[list[str] | None, typer.Option("--variant", help="Only this variant (repeatable).",
                                                         metavar="NAME")] = None,
    run: Annotated[list[str] | None, typer.Option("--run", help="Only this run key (repeatable).",
                                                     metavar="KEY")] = None,
    out_file: Annotated[Path | None, typer.Option("--out", help="Write one combined .rrd instead of opening "
                                                     "the viewer.", metavar="FILE.rrd")] = None,
    web: Annotated[bool, typer.Option("--web", help="Open them in the web viewer (`rerun --web-viewer`): for a "
                                      "machine without a display.")] = False,
) -> None:
    """Open the recordings of a results directory side by side in the Rerun viewer, or write
    them into one .rrd. Each recording is named `EXPERIMENT [VARIANT] grid G rep R`; with more
    than one run, a comparison recording overlays log10 V of the runs of each grid point.

    Without a display use --web (serves the web viewer; open the address it prints) or --out
    (then copy the file, or `rerun --serve-web` on the remote machine and connect).

    Example: `swarmctl view results/greedy`; `swarmctl view results/perturbation --variant greedy
    --out compare.rrd`; `swarmctl view results/greedy --web`
    """
    from swarmctl.io.recording_compare import combine, rerun_binary, select_runs, write_compare
    from swarmctl.io.store import ResultsDir
    from swarmctl.io.verify import read_dataset

    if out_file is not None and out_file.suffix != ".rrd":
        raise SwarmctlError(f"--out: expected a FILE.rrd, got {out_file}")
    if out_file is None and not web and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise SwarmctlError("no display (DISPLAY is not set): use --web to serve the web viewer, or --out FILE.rrd "
                            "to write one file to open elsewhere")
    runs = read_dataset(results_dir, "runs")
    manifest = ResultsDir(results_dir).manifest() or {}
    rows = select_runs(runs, list(variant or []), list(run or []))
    recorded = [r for r in rows if r["recording"] and (results_dir / r["recording"]).is_file()]
    if not recorded:
        raise SwarmctlError(f"RESULTS_DIR: no recordings among the {len(rows)} selected runs of {results_dir} "
                            "(record.rerun in the spec says which runs write one)")
    experiment = manifest.get("experiment", results_dir.name)
    paths = [results_dir / r["recording"] for r in recorded]
    with tempfile.TemporaryDirectory(prefix="swarmctl-view-") as scratch:
        if len(rows) > 1:
            steps = read_dataset(results_dir, "steps", ["run_key", "step", "t", "objective"])
            if steps is not None:
                compare = Path(scratch) / "compare.rrd"
                plan = ResultsDir(results_dir).plan_points()
                words = {point: ", ".join(f"{k}={v}" for k, v in sorted(params.items()))
                         for point, params in plan.items()}  # each grid point's parameters, in its view's title
                write_compare(compare, experiment, rows, steps, words)
                paths.append(compare)
        if out_file is not None:
            combine(paths, out_file)
            out.print(f"wrote {out_file} ({len(recorded)} recordings{' and the comparison' if len(rows) > 1 else ''}); "
                      f"view: rerun {out_file}", markup=False)
            if not web:
                return
            paths = [out_file]
        command = [rerun_binary(), *(["--web-viewer"] if web else []), *map(str, paths)]
        if web:
            err.print("serving the web viewer (open the address rerun prints; Ctrl-C stops it)", markup=False)
        try:
            code = subprocess.run(command, check=False).returncode
        except KeyboardInterrupt:
            code = 0
    if code:
        raise typer.Exit(code)
