"""The value types of a task file: strict numbers, expressions and strict models.

Every model of :mod:`proprio.tasks.schema`, and the schema fragment each cost
term contributes (:mod:`proprio.tasks.terms`), is built from these, so that a
term's own keys follow the same rules as the rest of the file: unknown keys
are errors, ``null`` in a nested setting is an error, a quoted number is a
type error, and a number may be an arithmetic expression over parameters.
"""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    PlainValidator,
    Strict,
    WithJsonSchema,
    field_validator,
)

from proprio.tasks.expressions import ExpressionError, parse_expression

__all__ = [
    "Count",
    "ExprValue",
    "Finite",
    "Fraction",
    "NoNullModel",
    "NonNegative",
    "Positive",
    "StrictModel",
    "UnitOpen",
]


class StrictModel(BaseModel):
    """Unknown keys are errors: a typo must never be silently ignored."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class NoNullModel(StrictModel):
    """A nested setting: ``null`` is an error, not a silent "inherit".

    A setting left out inherits its default (deep-merged), and one written
    as ``null`` would do the same without a word: ``cop_mm: null``, meant as
    "no CoP tolerance", would keep the inherited value.
    """

    @field_validator("*", mode="before")
    @classmethod
    def _no_null(cls, value: object) -> object:
        if value is None:
            raise ValueError("null is not a value here: leave the key out to inherit its default")
        return value


def _expr_value(value: object) -> float | str:
    """A finite number, or a string that parses as a whitelisted expression."""
    if isinstance(value, bool):
        raise ValueError(f"expected a number or an expression string, got {value!r}")
    if isinstance(value, int | float):
        if not math.isfinite(value):
            raise ValueError(f"numbers must be finite, got {value!r}")
        return float(value)
    if isinstance(value, str):
        try:
            return parse_expression(value).text
        except ExpressionError as exc:
            raise ValueError(str(exc)) from exc
    raise ValueError(f"expected a number or an expression string, got {value!r}")


#: A number or an arithmetic expression over parameters: ``0.03``, ``"s/2"``, ``"-w"``.
ExprValue = Annotated[
    float | str,
    PlainValidator(_expr_value),
    WithJsonSchema(
        {
            "anyOf": [
                {"type": "number"},
                {
                    "type": "string",
                    "description": "arithmetic over parameter names: numbers, names, "
                    "+ - * /, unary minus, parentheses (e.g. 's/2', '-w', '2*w')",
                },
            ]
        }
    ),
]


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError(f"must be finite, got {value!r}")
    return value


# Numbers are strict: "0.01" (a quoted string) is a type error, not silently a number.
Finite = Annotated[float, Strict(), AfterValidator(_finite)]
NonNegative = Annotated[float, Strict(), Field(ge=0.0), AfterValidator(_finite)]
Positive = Annotated[float, Strict(), Field(gt=0.0), AfterValidator(_finite)]
UnitOpen = Annotated[float, Strict(), Field(gt=0.0, lt=1.0)]
Fraction = Annotated[float, Strict(), Field(ge=0.0, lt=1.0)]
Count = Annotated[int, Strict(), Field(ge=1)]
