"""The Parquet tables: runs, steps, trajectories, goals and agents.

The schemas below are the documentation: every column has a fixed Arrow type and a
description stored in the file's field metadata, so ``pandas.read_parquet``,
pyarrow, polars and DuckDB read the same typed, snake_case columns.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from datetime import datetime

import numpy as np
import pyarrow as pa

from swarmctl.control import registry
from swarmctl.control.metrics import WALL_CLOCK
from swarmctl.core.goals import Goal
from swarmctl.sim.loop import RunResult
from swarmctl.sim.stop import STATUS_MEANINGS


def _schema(*fields: tuple[str, pa.DataType, str]) -> pa.Schema:
    return pa.schema([pa.field(name, kind, nullable=True, metadata={"description": doc})
                      for name, kind, doc in fields])


RUNS_SCHEMA = _schema(
    ("run_key", pa.string(), "hash of the resolved run config and its seed; names the run's files"),
    ("experiment", pa.string(), "the spec's experiment name"),
    ("variant", pa.string(), "the spec's variant this run is (null for a spec without variants)"),
    ("spec_hash", pa.string(), "SHA-256 (16 hex digits) of the canonical resolved experiment spec "
                               "without its grid"),
    ("seed", pa.int64(), "root seed; the run's streams are SeedSequence(seed, spawn_key=(grid_index, repetition))"),
    ("grid_index", pa.int64(), "index of the run's grid point (0 without a sweep)"),
    ("repetition", pa.int64(), "Monte Carlo repetition at the grid point, 0-based"),
    ("controller", pa.string(), "controller kind"),
    ("goal", pa.string(), "goal kind"),
    ("n_agents", pa.int64(), "number of agents"),
    ("dim", pa.int64(), "3 in space, 2 for the planar model"),
    ("status", pa.string(), "why the run stopped, one of: "
                            + " | ".join(f"{status}: {meaning}" for status, meaning in STATUS_MEANINGS.items())),
    ("converged", pa.bool_(), "status == 'converged': the run reached objective <= tol (the column to filter on)"),
    ("message", pa.string(), "why the run stopped, in words"),
    ("steps", pa.int64(), "control steps taken"),
    ("total_time", pa.float64(), "total actuation (translation) time"),
    ("initial_objective", pa.float64(), "V at step 0"),
    ("final_objective", pa.float64(), "V at the last step (the value it stalled at, if stalled)"),
    ("wall_seconds", pa.float64(), "wall-clock seconds of the simulation, without building the problem or "
                                    "a process's one-off imports (varies between runs)"),
    ("started_at", pa.timestamp("us", tz="UTC"), "wall-clock start of the run (varies between runs)"),
    ("error", pa.string(), "the exception and traceback of a failed run, else null"),
    ("trajectory_every", pa.int64(), "the trajectories table holds every k-th step of this run and its last "
                                     "(record.every); null when no trajectories were written"),
    ("recording_agents", pa.int64(), "agents shown in the run's Rerun recording (all, or an evenly spaced "
                                     "sample of a large swarm); null without a recording"),
    ("recording", pa.string(), "the run's Rerun recording, relative to the results directory "
                               "(recordings/RUN_KEY.rrd); null without one"),
    ("engine", pa.string(), "how the run was computed: single (one run), batched (advanced together with the "
                            "other repetitions of its grid point; identical results) or shared (its batch's "
                            "runs had identical inputs and no randomness: computed once, the same numbers)"),
    ("batch_size", pa.int64(), "runs advanced together with this one, itself included (1 for single); a "
                               "batched run's wall_seconds is its batch's time divided by this"),
)

GOALS_SCHEMA = _schema(
    ("run_key", pa.string(), "the run (see runs.run_key)"),
    ("marker", pa.int64(), "index of the goal point (for points goals: the agent it belongs to)"),
    ("x", pa.float64(), "goal point x (world frame)"),
    ("y", pa.float64(), "goal point y"),
    ("z", pa.float64(), "goal point z (0 for the planar model)"),
    ("kind", pa.string(), "target: a fixed goal point (points, origin) | meeting_point: where a meeting goal's "
                          "agents were at the end (mean: their mean; agent k: agent k; pair: the two's midpoint)"),
)

AGENTS_SCHEMA = _schema(
    ("run_key", pa.string(), "the run (see runs.run_key)"),
    ("agent", pa.int64(), "agent index, 0-based"),
    ("x", pa.float64(), "final position x (world frame)"),
    ("y", pa.float64(), "final position y"),
    ("z", pa.float64(), "final position z (0 for the planar model)"),
    ("target_x", pa.float64(), "the agent's target x at the end: its goal point, or the meeting point (goals/); "
                               "null where the goal leaves this coordinate free"),
    ("target_y", pa.float64(), "target y (null where free)"),
    ("target_z", pa.float64(), "target z (null where free; 0 for the planar model)"),
    ("distance", pa.float64(), "final distance to the target over the coordinates the goal sets; null for an "
                               "agent the goal leaves free"),
    ("path_length", pa.float64(), "distance travelled under actuation: |v_i| x total_time (agents move only while "
                                  "translating, at their thrust's constant speed; position-noise jumps excluded)"),
)

_ARROW = {"string": pa.string(), "int64": pa.int64(), "float64": pa.float64()}


class _Metrics(Mapping[str, tuple[pa.DataType, str]]):
    """Name -> (Arrow type, description), read from the registry at each use (plugins load later)."""

    def __getitem__(self, name: str) -> tuple[pa.DataType, str]:
        metric = registry.metrics()[name]
        return _ARROW[metric.dtype], metric.description

    def __iter__(self) -> Iterator[str]:
        return iter(registry.metrics())

    def __len__(self) -> int:
        return len(registry.metrics())


#: Run-level numbers that controllers report (``ControllerReport.metrics``), as each
#: registered controller declares them (:mod:`swarmctl.control.metrics`). A runs table
#: carries the metric columns of the controllers it holds, after the fixed columns, in
#: this order.
METRICS: Mapping[str, tuple[pa.DataType, str]] = _Metrics()

#: Columns that depend on the wall clock and so differ between identical runs.
WALL_CLOCK_COLUMNS = ("wall_seconds", "started_at") + WALL_CLOCK
#: Columns that say how a run was executed (how the runner grouped it, which depends on the
#: workers and on what was already done), never what it computed.
EXECUTION_COLUMNS = WALL_CLOCK_COLUMNS + ("engine", "batch_size")

STEPS_SCHEMA = _schema(
    ("run_key", pa.string(), "the run (see runs.run_key)"),
    ("step", pa.int64(), "control step; 0 is the initial state"),
    ("t", pa.float64(), "actuation time after this step"),
    ("objective", pa.float64(), "V = 1/2 |C x - d|^2 after this step"),
    ("tau", pa.float64(), "actuation time of this step (0 for step 0)"),
    ("qx", pa.float64(), "orientation after this step: quaternion x (scalar-last, qw >= 0)"),
    ("qy", pa.float64(), "orientation quaternion y"),
    ("qz", pa.float64(), "orientation quaternion z"),
    ("qw", pa.float64(), "orientation quaternion w (scalar part)"),
)

TRAJECTORIES_SCHEMA = _schema(
    ("run_key", pa.string(), "the run (see runs.run_key)"),
    ("step", pa.int64(), "control step; 0 is the initial state"),
    ("agent", pa.int64(), "agent index, 0-based"),
    ("x", pa.float64(), "world position x after this step"),
    ("y", pa.float64(), "world position y"),
    ("z", pa.float64(), "world position z (0 for the planar model)"),
    ("thrust_x", pa.float64(), "world-frame thrust R v_i x after this step"),
    ("thrust_y", pa.float64(), "world-frame thrust y"),
    ("thrust_z", pa.float64(), "world-frame thrust z (0 for the planar model)"),
)


def parquet_options(schema: pa.Schema) -> dict:
    """How every table is written: zstd; dictionaries for the text columns only, and floats
    split by byte (random float64 positions neither repeat nor compress as they are: this
    writes large trajectories twice as fast and a tenth smaller than the defaults)."""
    return {
        "compression": "zstd",
        "use_dictionary": [f.name for f in schema if pa.types.is_string(f.type)],
        "column_encoding": {f.name: "BYTE_STREAM_SPLIT" for f in schema if pa.types.is_floating(f.type)},
    }


def param_column(path: str) -> str:
    """The runs-table column of a swept key path: ``noise.thrust_sigma`` -> ``noise_thrust_sigma``."""
    name = path.replace(".", "_").replace("-", "_")
    return f"sweep_{name}" if name in RUNS_SCHEMA.names or name in METRICS else name


def _param_type(values: list) -> pa.DataType:
    """One Arrow type for a parameter's values across runs (nulls aside): bool, int64,
    float64 (ints and floats mixed), or string (text, and lists or mappings as JSON); null
    when no run has a value (``max_time`` left unset)."""
    values = [v for v in values if v is not None]
    if not values:
        return pa.null()
    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return pa.float64()
    return pa.string()


def _param_value(value, kind: pa.DataType):
    if value is None:
        return None
    if kind == pa.float64():
        return float(value)
    if kind == pa.string() and not isinstance(value, str):
        return json.dumps(value, sort_keys=True, separators=(",", ":"))
    return value


#: Prefix of the columns that hold every value of a run's resolved spec (``spec.controller.tol``).
SPEC_PREFIX = "spec."


def runs_table(records: list[dict], axes: dict[str, list] | None = None) -> pa.Table:
    """The runs table of run records (``swarmctl.experiment.worker.finish``), in the given order.

    After the fixed columns come the swept parameters (the value each run used: a variant
    may set a swept key), then the metrics that the runs' controllers reported, then
    ``spec.<key path>``: every value of each run's resolved spec, typed (lists as JSON).
    """
    axes = axes or {}
    columns = {}
    derived = {  # columns computed from the record, so that they can never disagree with it
        "converged": lambda r: r.get("status") == "converged",
        "recording": lambda r: f"recordings/{r['run_key']}.rrd" if r.get("recorded") else None,
    }
    for name in RUNS_SCHEMA.names:
        values = [derived[name](record) if name in derived else record.get(name) for record in records]
        if name == "started_at":
            values = [datetime.fromisoformat(v) if isinstance(v, str) else v for v in values]
        columns[name] = values
    fields = list(RUNS_SCHEMA)

    def add(name: str, values: list, doc: str) -> None:
        kind = _param_type(values)
        columns[name] = [_param_value(v, kind) for v in values]
        fields.append(pa.field(name, kind, metadata={"description": doc}))

    for path in axes:
        add(param_column(path), [record["params"].get(path) for record in records],
            f"swept parameter {path}: the value this run used (null where its controller or goal kind has no such key)")
    present = {name for record in records for name in record.get("metrics", {})}
    unknown = present - set(METRICS)
    if unknown:
        raise ValueError(f"Expected metrics named in tables.METRICS, got {sorted(unknown)}")
    for name, (kind, doc) in METRICS.items():
        if name in present:
            columns[name] = [record.get("metrics", {}).get(name) for record in records]
            fields.append(pa.field(name, kind, nullable=True, metadata={"description": doc}))
    paths: dict[str, None] = {}
    for record in records:
        paths.update(dict.fromkeys(record.get("values", {})))
    for path in sorted(paths):
        add(SPEC_PREFIX + path, [record.get("values", {}).get(path) for record in records],
            f"the run's resolved spec value {path} (null where its kinds have no such key)")
    return pa.table(columns, schema=pa.schema(fields))


def _pad3(array: np.ndarray) -> np.ndarray:
    """Planar (.., 2) arrays get z = 0 so every table has x, y, z."""
    if array.shape[-1] == 3:
        return array
    return np.concatenate([array, np.zeros(array.shape[:-1] + (1,))], axis=-1)


def steps_table(run_key: str, result: RunResult) -> pa.Table:
    k = len(result.time)
    quat = result.quaternions()
    columns = [
        pa.array([run_key] * k, pa.string()),
        pa.array(np.arange(k, dtype=np.int64)),
        pa.array(result.time),
        pa.array(result.objective),
        pa.array(result.duration),
        *(pa.array(np.ascontiguousarray(quat[:, j])) for j in range(4)),
    ]
    return pa.Table.from_arrays(columns, schema=STEPS_SCHEMA)


def _xyz(array: np.ndarray) -> list[pa.Array]:
    """The x, y, z columns of ``(rows, 3)`` (planar rows get z = 0: every table has x, y, z)."""
    array = _pad3(array)
    return [pa.array(np.ascontiguousarray(array[:, j])) for j in range(3)]


def frames_table(run_key: str, steps: np.ndarray, agents: np.ndarray, positions: np.ndarray,
                 thrust: np.ndarray) -> pa.Table:
    """Trajectory rows of frames ``(k, m, d)`` taken after ``steps`` ``(k,)`` of the agents ``agents`` ``(m,)``."""
    k, m = positions.shape[:2]
    columns = [pa.array([run_key] * (k * m), pa.string()), pa.array(np.repeat(np.asarray(steps, dtype=np.int64), m)),
               pa.array(np.tile(np.asarray(agents, dtype=np.int64), k)), *_xyz(positions.reshape(k * m, -1)),
               *_xyz(thrust.reshape(k * m, -1))]
    return pa.Table.from_arrays(columns, schema=TRAJECTORIES_SCHEMA)


def trajectories_table(run_key: str, result: RunResult) -> pa.Table:
    """The recorded frames of ``result`` (every step and agent unless it was recorded with a
    stride or a sample)."""
    frames = result.frames
    agents = np.arange(result.n_agents) if frames.agents is None else frames.agents
    return frames_table(run_key, frames.steps, agents, frames.positions, frames.world_thrust)


def agents_table(run_key: str, result: RunResult, goal: Goal) -> pa.Table:
    """One row per agent: final position, target (``Goal.targets``), final distance to it, path length (O(n))."""
    final = np.asarray(result.final.positions, dtype=float)
    targets, _ = goal.targets(final)
    free = np.isnan(targets)
    gap = np.where(free, 0.0, final - np.where(free, 0.0, targets))
    # A numerical_error run's positions can overflow here: the distance is then inf, and the run's
    # status and message already say so in words (no numpy warning on top).
    with np.errstate(over="ignore", invalid="ignore"):
        distance = np.where(free.all(axis=1), np.nan, np.sqrt((gap * gap).sum(axis=1)))
        speed = np.sqrt((np.asarray(result.final.thrust, dtype=float) ** 2).sum(axis=1))
        path = speed * (result.total_time if np.isfinite(result.total_time) else np.nan)
    n = len(final)
    targets3 = _pad3(targets)

    def column(values: np.ndarray) -> pa.Array:
        return pa.array(np.ascontiguousarray(values), mask=np.isnan(values))

    columns = [pa.array([run_key] * n, pa.string()), pa.array(np.arange(n, dtype=np.int64)), *_xyz(final),
               *(column(targets3[:, j]) for j in range(3)), column(distance), column(path)]
    return pa.Table.from_arrays(columns, schema=AGENTS_SCHEMA)


def goals_table(run_key: str, result: RunResult, goal: Goal | None = None) -> pa.Table:
    """The goal points of a run: the fixed targets (the origin), and for a meeting goal
    (``goal``, the run's) the point where its agents were at the end."""
    markers = _pad3(np.asarray(result.markers, dtype=float).reshape(-1, result.dim)) if len(result.markers) \
        else np.zeros((0, 3))
    kinds = ["target"] * len(markers)
    if goal is not None:
        _, meeting = goal.targets(np.asarray(result.final.positions, dtype=float))
        if meeting is not None:
            markers = np.vstack([markers, _pad3(meeting[None, :])])
            kinds.append("meeting_point")
    k = len(markers)
    columns = [pa.array([run_key] * k, pa.string()), pa.array(np.arange(k, dtype=np.int64)), *_xyz(markers),
               pa.array(kinds, pa.string())]
    return pa.Table.from_arrays(columns, schema=GOALS_SCHEMA)
