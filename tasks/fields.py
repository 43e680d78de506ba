"""Field types shared by the task-file models: strict, finite numbers and strict models.

Numbers are strict: ``"0.01"`` (a quoted string) is a type error, not
silently a number, and a setting written as ``null`` is an error rather than
a silent "inherit" (:class:`NoNull`).
"""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, Strict, field_validator

__all__ = [
    "Count",
    "Finite",
    "Fraction",
    "NoNull",
    "NonNegative",
    "Positive",
    "StrictModel",
    "UnitOpen",
]


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError(f"must be finite, got {value!r}")
    return value


Finite = Annotated[float, Strict(), AfterValidator(_finite)]
NonNegative = Annotated[float, Strict(), Field(ge=0.0), AfterValidator(_finite)]
Positive = Annotated[float, Strict(), Field(gt=0.0), AfterValidator(_finite)]
UnitOpen = Annotated[float, Strict(), Field(gt=0.0, lt=1.0)]
Fraction = Annotated[float, Strict(), Field(ge=0.0, lt=1.0)]
Count = Annotated[int, Strict(), Field(ge=1)]


class StrictModel(BaseModel):
    """Unknown keys are errors: a typo must never be silently ignored."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class NoNull(StrictModel):
    """A nested setting: ``null`` is an error, not a silent "inherit".

    A setting left out inherits its default (deep-merged), and one written
    as ``null`` did the same without a word: ``cop_mm: null``, meant as "no
    CoP tolerance", kept the inherited 3 mm.
    """

    @field_validator("*", mode="before")
    @classmethod
    def _no_null(cls, value: object) -> object:
        if value is None:
            raise ValueError("null is not a value here: leave the key out to inherit its default")
        return value
