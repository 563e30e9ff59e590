"""Several runs of a results directory in one viewer: which recordings, a comparison recording
of their objectives, and one combined ``.rrd`` (``swarmctl view``, docs/recordings.md).

The comparison recording (application id ``swarmctl-compare``, so its blueprint is its own) holds
``compare/grid_<i>/<variant>/<rep>``: ``Scalars`` of log10 V of each selected run on the ``step``
and ``t`` timelines, from the steps dataset; one time series view per grid point overlays its
runs. Combining is ``rerun rrd merge``, which keeps every recording (and its name) apart.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from shutil import which

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import rerun as rr

from swarmctl.core.errors import BadInput

from .atomic import atomic_path
from .recording import timeline_times
from .recording_layout import compare_blueprint


def rerun_binary() -> str:
    """The ``rerun`` viewer beside this Python (the venv's), else the one on PATH."""
    here = Path(sys.executable).with_name("rerun")
    if here.is_file():
        return str(here)
    found = which("rerun")
    if found is None:
        raise BadInput("the rerun viewer is not installed (pip install rerun-sdk)")
    return found


def select_runs(runs: pa.Table, variants: list[str], keys: list[str]) -> list[dict]:
    """The runs table's rows (as dicts, in table order) of the given variants and run keys (all
    when none is given); ``BadInput`` for a name the table does not hold."""
    rows = runs.select(["run_key", "variant", "grid_index", "repetition", "recording"]).to_pylist()
    known_variants = sorted({str(r["variant"]) for r in rows if r["variant"] is not None})
    for variant in variants:
        if variant not in known_variants:
            raise BadInput(f"--variant: unknown variant {variant!r} (this directory has: "
                            f"{', '.join(known_variants) or 'none'})")
    known_keys = {r["run_key"] for r in rows}
    for key in keys:
        if key not in known_keys:
            raise BadInput(f"--run: unknown run key {key!r} (swarmctl show DIR lists them)")
    return [r for r in rows if (not variants or r["variant"] in variants) and (not keys or r["run_key"] in keys)]


def write_compare(path: Path, experiment: str, rows: list[dict], steps: pa.Table,
                  grid_words: dict[int, str]) -> None:
    """The comparison recording of ``rows`` (runs table rows) from the steps dataset."""
    rec = rr.RecordingStream(application_id="swarmctl-compare", recording_id=f"{experiment}-compare")
    grids = sorted({int(r["grid_index"]) for r in rows})
    try:
        rec.save(path, default_blueprint=compare_blueprint([(g, grid_words.get(g, "")) for g in grids]))
        rec.send_recording_name(f"{experiment}: objectives compared ({len(rows)} runs)")
        keys = pa.array([r["run_key"] for r in rows])
        mask = pc.is_in(steps.column("run_key"), value_set=keys)
        table = steps.filter(mask).select(["run_key", "step", "t", "objective"]).to_pandas()
        for row, (key, group) in _by_run(rows, table.sort_values(["run_key", "step"], kind="stable")):
            values = group["objective"].to_numpy(dtype=np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                log_v = np.where(values > 0, np.log10(values), np.nan)
            t, _ = timeline_times(group["t"].to_numpy())
            variant = row["variant"] if row["variant"] is not None else "run"
            entity = f"compare/grid_{row['grid_index']}/{variant}/{row['repetition']}"
            rec.log(entity, rr.SeriesLines(names=f"{variant} rep {row['repetition']} ({key})"), static=True)
            rec.send_columns(entity, indexes=[rr.TimeColumn("step", sequence=group["step"].to_numpy()),
                                              rr.TimeColumn("t", duration=t)],
                             columns=rr.Scalars.columns(scalars=log_v), strict=True)
        rec.flush()
    finally:
        rec.disconnect()


def _by_run(rows: list[dict], table):
    groups = dict(tuple(table.groupby("run_key", sort=False)))
    return [(row, (row["run_key"], groups[row["run_key"]])) for row in rows if row["run_key"] in groups]


def combine(paths: list[Path], out: Path) -> None:
    """One ``.rrd`` holding every recording of ``paths`` (``rerun rrd merge``), written atomically."""
    with atomic_path(out) as tmp:
        done = subprocess.run([rerun_binary(), "rrd", "merge", *map(str, paths), "-o", str(tmp)],
                              capture_output=True, text=True, timeout=600, check=False)
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["(no message)"])[-1]
            raise BadInput(f"--out: rerun rrd merge failed: {last}")
