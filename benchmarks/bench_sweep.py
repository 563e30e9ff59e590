"""Wall time of one sweep on each executor, measured side by side in one run.

The sweep is ``experiments/perturbation.yaml`` with 100 repetitions of its two
variants (200 runs; recordings of the first repetition only), run by the real CLI
into fresh directories: inline, ``--jobs 2`` and ``--scheduler local:2``. Prints the
wall time of each and its ratio to inline, and checks that the steps datasets are
byte-identical. Run: ``.venv/bin/python benchmarks/bench_sweep.py [REPETITIONS]``.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWARMCTL = str(Path(sys.executable).with_name("swarmctl"))
MODES = {"inline": [], "--jobs 2": ["--jobs", "2"], "--scheduler local:2": ["--scheduler", "local:2"]}


def main(repetitions: int = 100) -> None:
    seconds = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, flags in MODES.items():
            out = Path(tmp) / name.replace(" ", "_").replace(":", "_")
            start = time.perf_counter()
            subprocess.run([SWARMCTL, "run", str(ROOT / "experiments" / "perturbation.yaml"), "-r", str(repetitions),
                            "--out", str(out), "--quiet", *flags], check=True)
            seconds[name] = time.perf_counter() - start
        steps = {name: (Path(tmp) / name.replace(" ", "_").replace(":", "_") / "steps" / "part-00000.parquet")
                 .read_bytes() for name in MODES}
    runs = 2 * repetitions
    print(f"perturbation.yaml, {runs} runs (wall time of the whole command, including start-up)")
    for name, value in seconds.items():
        print(f"  {name:<22} {value:7.2f} s   {value / seconds['inline']:5.2f} x inline")
    print(f"  steps datasets byte-identical: {len(set(steps.values())) == 1}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100)
