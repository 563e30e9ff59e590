"""The base of every spec section: unknown keys and non-finite numbers are errors."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class StrictModel(BaseModel):
    """A pydantic model that forbids unknown keys (the loader suggests the nearest known
    one), rejects NaN and inf, and validates its defaults."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True)
