"""Kill a sweep at random moments and check that no run is lost, duplicated or corrupted (docs/signals.md).

Each trial starts ``swarmctl run`` on a sweep of 2,000 small runs (inline or ``--jobs 2``), sends one of
SIGKILL, SIGTERM, SIGINT or SIGTERM to the whole process group at a random moment, checks
what the signal left (exit code 130 and datasets that hold exactly the finished records for
SIGINT/SIGTERM; no worker alive and no record written after a SIGKILL), then runs the same
command again and compares every table with an uninterrupted run (wall-clock and grouping columns left out).

    PYTHONPATH=. python benchmarks/kill_trials.py --trials 20 --seed 1
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
import psutil

from swarmctl.io.tables import EXECUTION_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
SPEC = """\
experiment: trials
seed: 7
swarm: {n: 20, dim: 3, positions: {sample: normal, scale: 5}, thrust: {sample: sphere}}
goal: {kind: points, targets: {sample: normal, scale: 2}}
controller: {kind: greedy, solver: exact, tol: 0, max_steps: 100, stall_steps: 100000}
record: {trajectories: true, rerun: none}
"""
SWEEP = ["swarm.speed=1,2,3,4,5,6,7,8", "--repetitions", "250"]
TABLES = ("runs", "steps", "goals", "trajectories")
HOW = ("SIGKILL", "SIGTERM", "SIGINT", "SIGTERM to the group")


def swarmctl(spec: Path, out: Path, jobs: int, **popen) -> subprocess.Popen:
    args = [sys.executable, "-m", "swarmctl.cli", "run", str(spec), *SWEEP, "--out", str(out), "--quiet"]
    return subprocess.Popen(args + (["--jobs", str(jobs)] if jobs > 1 else []), cwd=ROOT,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **popen)


def records(out: Path) -> dict[str, dict]:
    """The committed records, by run key (the latest of a run computed again)."""
    found = {}
    for path in sorted((out / "parts").glob("*/records.jsonl"), key=lambda p: p.stat().st_mtime_ns):
        for line in path.read_bytes().splitlines():
            record = json.loads(line)
            found[record["run_key"]] = record
    return found


def committed(out: Path) -> dict[Path, int]:
    return {path: path.stat().st_mtime_ns for path in (out / "parts").glob("*/records.jsonl")}


def tables(out: Path) -> dict[str, pd.DataFrame]:
    found = {name: pd.read_parquet(out / name) for name in TABLES}
    # how a run was grouped (engine, batch_size) depends on the workers and on what was done already
    found["runs"] = found["runs"].drop(columns=[c for c in EXECUTION_COLUMNS if c in found["runs"]])
    return found


def trial(spec: Path, out: Path, reference: dict[str, pd.DataFrame], how: str, jobs: int, delay: float) -> dict:
    process = swarmctl(spec, out, jobs, start_new_session=True)
    time.sleep(delay)  # a random moment: before, during or between runs
    children = psutil.Process(process.pid).children(recursive=True) if process.poll() is None else []
    try:
        if how == "SIGTERM to the group":
            os.killpg(process.pid, signal.SIGTERM)
        else:
            process.send_signal(getattr(signal, how))
    except ProcessLookupError:  # the sweep ended first
        pass
    _, stderr = process.communicate(timeout=120)
    seen, written = records(out), committed(out)
    problems = []
    deadline = time.monotonic() + 30
    while [c for c in children if _alive(c)]:
        if time.monotonic() > deadline:
            problems.append(f"workers alive 30 s after the signal: {[c.pid for c in children if _alive(c)]}")
            break
        time.sleep(0.05)
    time.sleep(1.0)
    if committed(out) != written:
        problems.append("a record was written after the parent ended")
    failed = [r["run_key"] for r in records(out).values() if r["status"] == "failed"]
    if failed:
        problems.append(f"failed records: {failed}")
    if how != "SIGKILL" and process.returncode == 130:
        if "again to resume" not in stderr:
            problems.append(f"no resume line: {stderr[-300:]!r}")
        for name in TABLES:
            part = out / name / "part-00000.parquet"
            if (out / name).is_dir() and (not part.is_file() or set(pd.read_parquet(part)["run_key"]) != set(seen)):
                problems.append(f"{name} does not hold exactly the {len(seen)} finished records")
        # an invocation interrupted before it wrote into the directory (while Python imports or the spec
        # loads) leaves nothing there; from its manifest on, it gets its history line
        if (out / "manifest.json").is_file() and not (out / "history.jsonl").is_file():
            problems.append("no history line for the interrupted invocation")
    elif how != "SIGKILL" and process.returncode != 0:  # 0: the sweep ended before the signal
        problems.append(f"exit code {process.returncode}: {stderr[-300:]!r}")
    resumed = swarmctl(spec, out, jobs)
    _, resumed_err = resumed.communicate(timeout=600)
    if resumed.returncode != 0:
        problems.append(f"the resumed run exited {resumed.returncode}: {resumed_err[-300:]!r}")
    final = tables(out)
    keys = final["runs"]["run_key"]
    lost = sorted(set(reference["runs"]["run_key"]) - set(keys))
    duplicated = int(keys.duplicated().sum())
    corrupted = [name for name in TABLES if not final[name].equals(reference[name])]
    return {"how": how, "jobs": jobs, "delay_s": round(delay, 2), "exit": process.returncode,
            "finished_before_resume": len(seen), "lost": len(lost), "duplicated": duplicated,
            "corrupted": corrupted, "problems": problems}


def _alive(process: psutil.Process) -> bool:
    try:
        return process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--min-delay", type=float, default=1.0, help="earliest moment to signal, seconds after start")
    parser.add_argument("--max-delay", type=float, default=12.0, help="latest moment to signal, seconds after start")
    parser.add_argument("--how", choices=HOW, help="always this signal (default: each in turn)")
    parser.add_argument("--jobs", type=int, choices=(1, 2), help="always this many processes (default: at random)")
    args = parser.parse_args()
    rng = random.Random(args.seed)
    work = Path(tempfile.mkdtemp(prefix="kill-trials-"))
    spec = work / "trials.yaml"
    spec.write_text(SPEC)
    reference_out = work / "reference"
    done = swarmctl(spec, reference_out, 1)
    done.communicate(timeout=600)
    assert done.returncode == 0
    reference = tables(reference_out)
    bad = 0
    for number in range(args.trials):
        how, jobs = args.how or HOW[number % len(HOW)], args.jobs or rng.choice((1, 2))
        delay = rng.uniform(args.min_delay, args.max_delay)
        result = trial(spec, work / f"trial-{number}", reference, how, jobs, delay)
        bad += bool(result["lost"] or result["duplicated"] or result["corrupted"] or result["problems"])
        print(json.dumps(result), flush=True)
    print(f"{args.trials} trials, {bad} with a lost, duplicated or corrupted run or another problem")
    shutil.rmtree(work, ignore_errors=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
