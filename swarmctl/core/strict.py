"""The base of every spec section: unknown keys, non-finite numbers, lax types and integers
beyond int64 are errors."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Strict, field_validator

#: Every integer of a spec fits the int64 columns of the runs table (docs/limits.md).
INT64 = (-(2**63), 2**63)


class StrictModel(BaseModel):
    """A pydantic model that forbids unknown keys (the loader suggests the nearest known
    one), rejects NaN and inf, validates its defaults, and is strict: a boolean or a string
    is never a number (``swarm.n: true``, ``seed: "3"``), an integer key takes no float;
    a float key takes an integer. Every integer key is within int64."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True, strict=True)

    @field_validator("*", mode="after")
    @classmethod
    def _int64(cls, value: Any) -> Any:
        if isinstance(value, int) and not isinstance(value, bool) and not INT64[0] <= value < INT64[1]:
            raise ValueError(f"expected an integer in [-2^63, 2^63) (the runs table's int64), got {value}")
        return value


#: Items of a tuple key: YAML gives a list, which a strict tuple refuses, so such a key is
#: declared lax (``Field(strict=False)``) and its items strict.
Int = Annotated[int, Strict()]
Float = Annotated[float, Strict()]
