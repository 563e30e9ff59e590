"""The experiment spec: pydantic models of the YAML file.

A run is fully described by its spec and its seed. Vectors (initial positions,
thrust, goal targets) are either explicit lists of ``n`` rows of ``d`` numbers or a
sampler ``{sample: normal, scale: 5}``. Loading, line numbers, overrides and the
wording of errors live in :mod:`swarmctl.experiment.loader`; this module only says what
a valid spec is.
"""

from __future__ import annotations

import difflib
import json
import math
import re
from typing import TYPE_CHECKING, Annotated, Any, Literal, Union, get_args

from pydantic import BaseModel, Discriminator, Field, Tag, field_validator, model_validator
from pydantic.fields import FieldInfo

from swarmctl.control import registry
from swarmctl.control.settings import ControllerSettings
from swarmctl.core.strict import Int, StrictModel
from swarmctl.io.records import spec_hash_of

from .consistency import COORDINATE_BOUND, THRUST_RANGE, SpecConsistencyError, consistency_problems
from .grid import LimitsSpec, SweepAxis, axis_count, count_text
from .seeding import SeedingSpec


class NormalSampler(StrictModel):
    """Independent normal coordinates, ``mean + scale * N(0, 1)``."""

    sample: Literal["normal"]
    scale: float = Field(1.0, gt=0, le=COORDINATE_BOUND)
    mean: float = Field(0.0, ge=-COORDINATE_BOUND, le=COORDINATE_BOUND)


class UniformSampler(StrictModel):
    """Independent uniform coordinates on ``[low, high)``."""

    sample: Literal["uniform"]
    low: float = Field(-1.0, ge=-COORDINATE_BOUND, le=COORDINATE_BOUND)
    high: float = Field(1.0, ge=-COORDINATE_BOUND, le=COORDINATE_BOUND)

    @model_validator(mode="after")
    def _ordered(self):
        if not self.high > self.low:
            raise ValueError(f"expected high > low, got low = {self.low}, high = {self.high}")
        if not math.isfinite(self.high - self.low):  # numpy's uniform refuses it at run time
            raise ValueError(f"expected a finite width high - low, got low = {self.low}, high = {self.high}")
        return self


class PositiveOctantSampler(StrictModel):
    """Unit vectors in the positive octant, ``rand(3, n)`` normalized (reference code)."""

    sample: Literal["positive-octant"]


class SphereSampler(StrictModel):
    """Points uniform on the sphere of the given radius (unit: directions)."""

    sample: Literal["sphere"]
    radius: float = Field(1.0, gt=0, le=COORDINATE_BOUND)


Sampler = Annotated[
    NormalSampler | UniformSampler | PositiveOctantSampler | SphereSampler,
    Field(discriminator="sample"),
]

ExplicitVectors = list[list[float]]


def _vector_kind(value: Any) -> str | None:
    if isinstance(value, list):
        return "explicit"
    if isinstance(value, (dict, BaseModel)):  # a mapping when validating, a model when serializing
        return "sampler"
    return None


Vectors = Annotated[
    Annotated[ExplicitVectors, Tag("explicit")] | Annotated[Sampler, Tag("sampler")],
    Discriminator(
        _vector_kind,
        custom_error_type="vectors_type",
        custom_error_message="expected a list of rows or a sampler mapping such as {sample: normal, scale: 1}",
    ),
]


class SwarmSpec(StrictModel):
    """The agents: how many, in which dimension, where they start and how they thrust."""

    n: int = Field(3, ge=1, description="number of agents")
    dim: Literal[2, 3] = Field(3, description="3 for space, 2 for the planar model of the paper's section II")
    positions: Vectors = Field(
        default_factory=lambda: NormalSampler(sample="normal", scale=5.0),
        description="initial positions: n rows of dim numbers, or a sampler",
    )
    thrust: Vectors = Field(
        default_factory=lambda: PositiveOctantSampler(sample="positive-octant"),
        description="body-frame thrust vectors: n rows (any non-zero length = speed), or a sampler "
        "(sampled vectors are scaled to `speed`)",
    )
    speed: float = Field(1.0, ge=THRUST_RANGE[0], le=THRUST_RANGE[1],
                         description="speed |v_i| of sampled thrust vectors")

    @model_validator(mode="before")
    @classmethod
    def _n_from_rows(cls, data: Any) -> Any:
        """Without ``n``, explicit positions (or thrust vectors) say how many agents there are."""
        if isinstance(data, dict) and "n" not in data:
            for key in ("positions", "thrust"):
                rows = data.get(key)
                if isinstance(rows, list) and rows:
                    return {**data, "n": len(rows)}
        return data


class PointsGoal(StrictModel):
    """Every agent to its own fixed target."""

    kind: Literal["points"]
    targets: Vectors = Field(
        default_factory=lambda: NormalSampler(sample="normal", scale=2.0),
        description="goal positions: n rows of dim numbers, or a sampler",
    )


class OriginGoal(StrictModel):
    """All agents to the origin."""

    kind: Literal["origin"]


class MeanGoal(StrictModel):
    """All agents meet at their running mean (reduce the spread)."""

    kind: Literal["mean"]


class AgentGoal(StrictModel):
    """All agents meet agent ``agent`` (0-based), which moves too."""

    kind: Literal["agent"]
    agent: int = Field(ge=0)


class PairGoal(StrictModel):
    """Two agents meet; the others move freely (paper Fig. 2, right)."""

    kind: Literal["pair"]
    agents: tuple[Int, Int] = Field(strict=False, description="the two agents, 0-based")


class CoordinateTarget(StrictModel):
    """One coordinate of one agent to a value."""

    agent: int = Field(ge=0)
    axis: Literal["x", "y", "z"]
    value: float = Field(0.0, ge=-COORDINATE_BOUND, le=COORDINATE_BOUND)


class StartGoal(StrictModel):
    """Station keeping: every agent back to where it started (orbits)."""

    kind: Literal["start"]


class CoordinatesGoal(StrictModel):
    """Per-coordinate targets, e.g. agents 0-2 to x = 0 (reference NineDoF.m)."""

    kind: Literal["coordinates"]
    targets: list[CoordinateTarget] = Field(min_length=1)


GoalSection = Annotated[
    PointsGoal | OriginGoal | MeanGoal | AgentGoal | CoordinatesGoal | StartGoal | PairGoal,
    Field(discriminator="kind"),
]


def _controller_section() -> Any:
    """One settings model per registered controller kind (swarmctl.control.registry), told apart by ``kind``."""
    # Union over a tuple built at run time: ruff's X | Y rewrite of it is no expression.
    kinds = tuple(entry.settings for entry in registry.kinds().values())
    return Annotated[Union[kinds], Field(discriminator="kind")]  # noqa: UP007


if TYPE_CHECKING:
    class ControllerSection(ControllerSettings):
        """What mypy knows of the union built at run time: every member is a ControllerSettings with a kind."""

        kind: str
else:
    ControllerSection = _controller_section()


class NoiseSpec(StrictModel):
    """Disturbances after every control step (paper section III-G)."""

    thrust_sigma: float = Field(0.0, ge=0, description="eq. (36): std of the thrust-vector perturbation per agent "
                                "and step")
    position_sigma: float = Field(0.0, ge=0, description="std of the position process noise per agent and step")


#: ``record.every: auto`` keeps a run's trajectories table within this many rows (agent-steps,
#: about 60 bytes each before compression): the smallest stride that fits ``max_steps``.
TRAJECTORY_ROWS = 2_000_000
#: A Rerun recording shows at most this many agents (evenly spaced indices) ...
RECORDING_AGENTS = 1_000
#: ... and at most this many agent-frames (the smallest stride that fits ``max_steps``).
RECORDING_POINTS = 2_000_000


#: The values of ``record.rerun`` (true and false also: first and none).
RERUN_VALUES = ("first", "all", "none")


class RecordSpec(StrictModel):
    """What is written besides the runs and steps tables."""

    trajectories: bool = Field(True, strict=False, description="write the per-agent trajectories table")
    every: Literal["auto"] | int = Field(
        "auto", description="trajectories of every k-th step (and the last); auto: every step unless "
        f"(max_steps + 1) x n exceeds {TRAJECTORY_ROWS:,} rows, then the smallest stride that fits")
    rerun: Literal["first", "all", "none"] = Field(
        "first", description="Rerun .rrd recordings: of the first repetition of each grid point and variant, "
        "of every run, or none (true means first, false none)")

    @field_validator("every")
    @classmethod
    def _stride(cls, value: Any) -> Any:
        if value != "auto" and (isinstance(value, bool) or value < 1):
            raise ValueError(f"expected an integer >= 1 or 'auto', got {value!r}")
        return value

    def stride(self, n_agents: int, max_steps: int) -> int:
        """The trajectories' stride this run uses (``every``, or what ``auto`` resolves to)."""
        from swarmctl.sim.frames import stride

        return stride(n_agents, max_steps, TRAJECTORY_ROWS) if self.every == "auto" else int(self.every)

    @field_validator("rerun", mode="before")
    @classmethod
    def _boolean(cls, value: Any) -> Any:
        if value is True:
            return "first"
        if value is False:
            return "none"
        if value not in RERUN_VALUES:  # yes, on, 1: which would they mean? (YAML 1.2 reads yes as text)
            word = isinstance(value, str) and value.lower() not in ("yes", "no", "on", "off", "y", "n")
            close = difflib.get_close_matches(value, RERUN_VALUES, n=1) if word else []
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ValueError(f"expected one of 'first', 'all', 'none', true (= first) or false (= none), "
                             f"got {value!r}{hint}")
        return value


#: Not part of the spec hash: a directory's grid may grow, and limits bound what may run.

#: Seeds go to numpy's SeedSequence (any size) and to the int64 ``seed`` column of the runs table.
SEED_BOUND = 2**63

#: Names that become folder and file names: no separators, no leading dot, no newline, short.
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")


class ExperimentSpec(StrictModel):
    """One experiment: a swarm, a goal and a controller; ``seed`` fixes every random draw."""

    experiment: str = Field(description="name; outputs go to results/<experiment>/")
    description: str = ""
    plugins: list[str] = Field(default_factory=list, exclude_if=lambda names: not names, description="modules that "
                               "register controller kinds: NAME.py next to the spec, else on the Python path")
    seed: int = Field(0, ge=0, lt=SEED_BOUND, description="root seed of the run's numpy Generator")
    problem_seed: int | None = Field(
        None, ge=0, lt=SEED_BOUND, description="when set, the initial conditions (positions, thrust, goal targets) of "
        "every run come from this seed alone: one fixed problem, with Monte Carlo over the noise and the "
        "controller's randomness (paper Fig. 7c-d: 'given the same initial conditions')")
    seeding: SeedingSpec = Field(
        default_factory=SeedingSpec, exclude_if=lambda seeding: seeding == SeedingSpec(),
        description="common random numbers: 'common' gives repetition r the same problem (and noise and controller "
        "draws) at every grid point; default 'independent', each grid point its own (docs/seeding.md)")
    swarm: SwarmSpec = Field(default_factory=SwarmSpec)
    goal: GoalSection
    controller: ControllerSection
    noise: NoiseSpec = Field(default_factory=NoiseSpec)
    record: RecordSpec = Field(default_factory=RecordSpec)
    variants: dict[str, dict[str, Any]] = Field(
        default_factory=dict,
        description="named partial specs; each is merged over the rest of the spec and run with the same seed "
        "(same initial conditions), e.g. {random: {controller: {kind: random}}, greedy: {}}")
    sweep: dict[str, SweepAxis] = Field(
        default_factory=dict,
        description="a grid: key path -> values (a list, {range: [start, stop, step]}, {linspace: [a, b, num]} "
        "or {logspace: [a, b, num]}); every combination is run, e.g. {noise.thrust_sigma: [0, 0.05, 0.1]}")
    repetitions: int = Field(1, ge=1, description="Monte Carlo runs per grid point and variant, each with its "
                             "own independent seed stream")
    limits: LimitsSpec = Field(default_factory=LimitsSpec, description="bounds on runs, sweep values and agents, "
                               "checked before anything runs; not part of the spec hash (docs/limits.md)")

    @field_validator("sweep")
    @classmethod
    def _sweep_keys(cls, value: dict) -> dict:
        for key in value:
            head = key.split(".")[0]
            if head in ("sweep", "repetitions", "variants", "seed", "problem_seed", "experiment", "limits"):
                raise ValueError(f"expected a key path inside the run config, got {key!r} (use repetitions for "
                                 "Monte Carlo seeds)")
        return value

    @field_validator("experiment")
    @classmethod
    def _safe_name(cls, value: str) -> str:
        if not _NAME.fullmatch(value):
            raise ValueError(
                "expected a name of at most 100 letters, digits, '_', '-' or '.' that starts with a letter or digit, "
                f"got {value if len(value) <= 40 else value[:40] + '...'!r}"
            )
        return value

    @field_validator("variants")
    @classmethod
    def _variant_names(cls, value: dict) -> dict:
        for name in value:
            if not _NAME.fullmatch(name):
                raise ValueError(f"expected variant names of at most 100 letters, digits, '_', '-' or '.', got "
                                 f"{name if len(name) <= 40 else name[:40] + '...'!r}")
        return value

    @model_validator(mode="after")
    def _seeding_of_the_study(self):
        """``seeding`` says how the grid points of a study relate; a variant or a grid point with a
        mode of its own would no longer share its streams with the others of its point."""
        problems: list[tuple[tuple, str]] = [
            (("variants", name, "seeding"), f"expected no seeding in a variant (it applies to the whole study: set "
             f"it at the top level), got {variant['seeding']!r}")
            for name, variant in self.variants.items() if isinstance(variant, dict) and "seeding" in variant]
        problems += [(("sweep", key), f"expected a key path inside the run config, got {key!r} (seeding applies to "
                      "the whole study: run each mode into a directory of its own)")
                     for key in self.sweep if key.split(".")[0] == "seeding"]
        if problems:
            raise SpecConsistencyError(problems)
        return self

    @model_validator(mode="after")
    def _consistent(self):
        goal = self.goal.model_dump(mode="json")
        problems = consistency_problems(self.swarm.n, self.swarm.dim, self.swarm.model_dump(mode="json"), goal,
                                        self.controller.model_dump(mode="json"))
        if isinstance(self.swarm.thrust, list) and "speed" in self.swarm.model_fields_set:
            problems.append((("swarm", "speed"), "expected no speed with explicit thrust rows (each row's length is "
                             "its agent's speed), got both"))
        problems += self._limit_problems()
        if problems:
            raise SpecConsistencyError(problems)
        return self

    def _limit_problems(self) -> list[tuple[tuple, str]]:
        """Counts from the definitions (axis bounds, not their values), so nothing huge is ever made."""
        limits = self.limits
        problems: list[tuple[tuple, str]] = []
        if self.swarm.n > limits.agents:
            problems.append((("swarm", "n"), f"expected at most {limits.agents} agents (raise limits.agents to "
                             f"allow more), got {self.swarm.n}"))
        for key, limit, work, *how in self.controller.counts():
            if work > getattr(limits, limit):
                problems.append((("controller", key), f"expected at most {getattr(limits, limit)} {limit} (raise "
                                 f"limits.{limit} to allow more), got {f'{how[0]} = ' if how else ''}{work}"))
        if self.record.every != "auto" and self.record.every > limits.steps:
            problems.append((("record", "every"), f"expected at most {limits.steps} steps (raise limits.steps to "
                             f"allow more), got {self.record.every}"))
        counts = {path: axis_count(axis) for path, axis in self.sweep.items()}
        for path, count in counts.items():
            if count > limits.axis_values:
                problems.append((("sweep", path), f"expected at most {limits.axis_values} values on one axis (raise "
                                 f"limits.axis_values to allow more), got {count_text(count)}"))
        if any(count > limits.axis_values for count in counts.values()):
            return problems  # the grid's size follows; one line for the axis says it
        points = math.prod(counts.values())
        variants = max(1, len(self.variants))
        runs = points * variants * self.repetitions
        if runs > limits.runs:
            loc = ("repetitions",) if self.repetitions > 1 else ("sweep",) if self.sweep else ("variants",)
            problems.append((loc, f"repetitions x grid points x variants: expected at most {limits.runs} runs (raise "
                             f"limits.runs to allow more), got {self.repetitions} x {count_text(points)} x {variants}"
                             f" = {count_text(runs)}"))
        return problems

    def canonical_json(self, exclude: frozenset[str] = frozenset({"limits"})) -> str:
        """The resolved spec as canonical JSON (sorted keys, no whitespace): what is hashed.
        Without ``limits``: they bound what may run, not what a run is."""
        return json.dumps(self.model_dump(mode="json", exclude=set(exclude)), sort_keys=True, separators=(",", ":"))

    def spec_hash(self) -> str:
        """SHA-256 (first 16 hex digits) of the canonical resolved spec *without* its grid
        (``sweep``, ``repetitions``): a results directory belongs to one base experiment, and
        growing its grid or its repetitions reuses every run already done (runs are
        identified by their run keys)."""
        return spec_hash_of(self.model_dump(mode="json"))


def refresh() -> None:
    """Rebuild :class:`ExperimentSpec` when plugins registered controller kinds since it was built."""
    models = tuple(entry.settings for entry in registry.kinds().values())
    if models != get_args(ExperimentSpec.model_fields["controller"].annotation):
        ExperimentSpec.model_fields["controller"] = FieldInfo.from_annotation(_controller_section())
        ExperimentSpec.model_rebuild(force=True)
