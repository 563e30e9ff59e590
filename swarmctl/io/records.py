"""What a run's ``record.json`` must hold, and the failures that are the environment's, not the run's.

A record is written last (``swarmctl.experiment.worker.finish``) and marks its run done or
failed; a file there that is not a valid record (``{}``, a list, a number where text belongs)
is damage, never "done": :func:`record_problem` says what is wrong with it in the error style's
``expected ..., got ...``.
"""

from __future__ import annotations

import re
from datetime import datetime

from swarmctl.sim.stop import FAILED, STATUSES

KEY = re.compile(r"[0-9a-f]{16}")

_NUMBER = (int, float)
_OPTIONAL_NUMBER = (int, float, type(None))

#: The keys every record has, with the types their values may take (bool is not a number here).
RECORD_FIELDS: dict[str, tuple[type, ...]] = {
    "run_key": (str,), "experiment": (str,), "variant": (str, type(None)), "spec_hash": (str,),
    "seed": (int,), "grid_index": (int,), "repetition": (int,), "params": (dict,),
    "controller": (str,), "goal": (str,), "n_agents": (int,), "dim": (int,),
    "status": (str,), "message": (str,), "steps": (int,),
    "total_time": _OPTIONAL_NUMBER, "initial_objective": _OPTIONAL_NUMBER, "final_objective": _OPTIONAL_NUMBER,
    "wall_seconds": _NUMBER, "started_at": (str,), "error": (str, type(None)), "metrics": (dict,),
    "recorded": (bool,), "engine": (str,), "batch_size": (int,),
}
#: Keys a record may lack (a worker's failure record has neither of the first two; older records lack values).
OPTIONAL_FIELDS: dict[str, tuple[type, ...]] = {
    "trajectory_every": (int, type(None)), "recording_agents": (int, type(None)), "cause": (str,), "values": (dict,),
}

#: How ``finish`` words a run whose simulation was fine but whose files could not be written
#: (a full disk, a lost mount): the environment failed, not the run, so a plain rerun retries it.
OUTPUTS_FAILURE = "writing outputs:"


def _kind(value) -> str:
    return "null" if value is None else type(value).__name__


def record_problem(key: str, record) -> str | None:
    """None for a valid record of run ``key``; else what is wrong, as ``expected ..., got ...``."""
    if not isinstance(record, dict):
        return f"expected a JSON object (a run's record), got {_kind(record)}"
    missing = [name for name in RECORD_FIELDS if name not in record]
    if missing:
        shown = ", ".join(missing[:4]) + (f" and {len(missing) - 4} more" if len(missing) > 4 else "")
        return (f"expected a run's record ({len(RECORD_FIELDS)} keys: {', '.join(list(RECORD_FIELDS)[:3])}, ...), "
                f"got one without {shown}")
    for name, kinds in {**RECORD_FIELDS, **OPTIONAL_FIELDS}.items():
        if name not in record:
            continue
        value = record[name]
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            wanted = " or ".join("null" if k is type(None) else k.__name__ for k in kinds)
            return f"expected {name} of type {wanted}, got {_kind(value)} {str(value)[:40]!r}"
    if record["run_key"] != key:
        return f"expected run_key {key} (its folder's name), got {record['run_key'][:40]!r}"
    if record["status"] not in STATUSES:
        return f"expected status one of {', '.join(STATUSES)}, got {record['status'][:40]!r}"
    try:
        datetime.fromisoformat(record["started_at"])
    except ValueError:
        return f"expected started_at an ISO time, got {record['started_at'][:40]!r}"
    return None


def output_failure(record: dict) -> bool:
    """True for a run that failed only in writing its outputs (``cause: outputs``, or the message
    ``finish`` writes for it): recomputed by a plain rerun."""
    return record.get("status") == FAILED and (
        record.get("cause") == "outputs" or str(record.get("message", "")).startswith(OUTPUTS_FAILURE))


def marked(record: dict) -> dict:
    """The record as it is written: a failure in writing outputs says so in ``cause``."""
    if output_failure(record) and "cause" not in record:
        return {**record, "cause": "outputs"}
    return record


#: The keys a manifest must have for its directory to be trusted, with their types.
MANIFEST_FIELDS: dict[str, type] = {"experiment": str, "spec_hash": str, "spec": dict, "grid": dict, "run_keys": list}


def manifest_problem(manifest) -> str | None:
    """None for a usable manifest; else what is wrong, as ``expected ..., got ...``."""
    if not isinstance(manifest, dict):
        return f"expected a JSON object (the plan), got {_kind(manifest)}"
    for name, kind in MANIFEST_FIELDS.items():
        if not isinstance(manifest.get(name), kind):
            got = "no such key" if name not in manifest else _kind(manifest[name])
            return f"expected {name} of type {kind.__name__}, got {got}"
    if not isinstance(manifest["grid"].get("axes"), dict):
        return f"expected grid.axes a mapping, got {_kind(manifest['grid'].get('axes'))}"
    bad = [k for k in manifest["run_keys"] if not (isinstance(k, str) and KEY.fullmatch(k))]
    if bad:
        return f"expected run_keys of 16 hex digits, got {str(bad[0])[:40]!r}"
    return None
