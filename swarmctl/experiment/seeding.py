"""``seeding``: which of a run's random streams the grid points of a study share (common random
numbers, docs/seeding.md); ``swarmctl.experiment.build`` draws the streams."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from swarmctl.core.strict import StrictModel

#: The values of each ``seeding`` key: a stream of its own per grid point, or one per repetition shared by them.
SEEDING_VALUES = ("independent", "common")
Seeding = Literal["independent", "common"]


class SeedingSpec(StrictModel):
    """Which of a run's three random streams repetition r shares with the other grid points
    (common random numbers, docs/seeding.md). Variants of one grid point always share all
    three; ``common`` makes grid points share them too, so a sweep compares its values on the same
    problems (and, with ``noise: common``, the same noise draws)."""

    problems: Seeding = Field("independent", description="the initial conditions (positions, thrust, goal "
                              "targets): common gives repetition r the same problem at every grid point")
    noise: Seeding = Field("independent", description="the disturbances' stream (noise.*): common gives "
                           "repetition r the same standard-normal draws at every grid point (scaled by its sigma)")
    controller: Seeding = Field("independent", description="a randomized controller's stream (random "
                                "increments, sampled candidate rotations)")

    @model_validator(mode="before")
    @classmethod
    def _shorthand(cls, value: Any) -> Any:
        """``seeding: common`` (or ``independent``) sets all three streams."""
        if isinstance(value, str):
            if value not in SEEDING_VALUES:
                raise ValueError(f"expected 'independent', 'common' or a mapping {{problems: ..., noise: ..., "
                                 f"controller: ...}}, got {value!r}")
            return dict.fromkeys(cls.model_fields, value)
        return value
