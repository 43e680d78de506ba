"""The CoP term of Eq. 1 (core): ||C - C_d||^2_wc.

C is the measured centre of pressure over both shoes (Eq. 2), [x, y] in the
floating base; C_d the transition's ``cop`` target.  A reflection in the
sagittal plane negates y.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import Field

from proprio.tasks.mirroring import mirror_cop
from proprio.tasks.terms.base import (
    CostUndefinedError,
    FieldDef,
    ResolveContext,
    Row,
    Term,
    sqrt_weights,
)
from proprio.tasks.values import ExprValue, NonNegative

if TYPE_CHECKING:
    from proprio.sensing.measurement import Measurement
    from proprio.tasks.plan import MirrorRule

__all__ = ["COP", "CopSpec", "CopTerm"]


@dataclass(frozen=True)
class CopSpec:
    """The CoP target [x, y] (m) and its weights [w_x, w_y] (1/m^2)."""

    term: ClassVar[str] = "cop"
    target_m: tuple[float, float]
    weight: tuple[float, float]


class CopTerm(Term):
    """C - C_d, weighted: two rows (x, y)."""

    name = "cop"
    weight_key = "cop"
    builtin_weight = [1.0e4, 1.0e4]

    def weight_field(self) -> FieldDef:
        return (
            tuple[NonNegative, NonNegative] | None,
            Field(default=None, description="[w_x, w_y] of the CoP term, 1/m^2"),
        )

    def item_fields(self) -> dict[str, FieldDef]:
        return {
            "cop": (
                tuple[ExprValue, ExprValue] | None,
                Field(
                    description="CoP target [x, y], m, or null for no CoP term (the key is "
                    "required)"
                ),
            )
        }

    def weight(self, weights: Mapping[str, Any]) -> tuple[float, float]:
        return tuple(weights["cop"])  # type: ignore[return-value]

    def resolve(
        self, values: Mapping[str, Any], weights: Mapping[str, Any], ctx: ResolveContext
    ) -> CopSpec | None:
        raw = values.get("cop")
        if raw is None:
            return None
        target = (ctx.number(raw[0], "cop", 0), ctx.number(raw[1], "cop", 1))
        return CopSpec(target_m=target, weight=self.weight(weights))

    def mirror(self, spec: CopSpec, rule: MirrorRule) -> CopSpec:
        return replace(spec, target_m=mirror_cop(spec.target_m))

    def source_row(self, key: str, component: int, rule: MirrorRule) -> tuple[str, float]:
        return key, -1.0 if component == 1 else 1.0

    def residual(self, spec: CopSpec, measurement: Measurement) -> tuple[np.ndarray, np.ndarray]:
        if measurement.cop_base is None:
            why = measurement.cop_undefined_reason or "no reason given"
            raise CostUndefinedError(
                f"the objective has a CoP term but the CoP is undefined: {why}"
            )
        error = np.asarray(measurement.cop_base, dtype=float)[:2] - np.asarray(
            spec.target_m, dtype=float
        )
        return sqrt_weights(spec.weight, "w_c") * error, error

    def rows(self, spec: CopSpec) -> list[Row]:
        return [("cop", c, float(np.sqrt(spec.weight[c]))) for c in range(2)]


#: The CoP term.
COP = CopTerm()
