"""The shoe-clearance term (a plug-in): sqrt(w) * max(0, g_min - g), one-sided.

g is the gap between the two shoe plates that vision measures
(:attr:`~proprio.sensing.measurement.Measurement.shoe_gap_m`, from
:mod:`proprio.sensing.clearance`), g_min the transition's ``min_shoe_gap``.
A foot pressed against the other shoe hangs on it by friction, and no probe
of its leg moves it; the term is zero while the gap is wider than g_min.
A gap is the same on either side: a reflection keeps the term.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import Field

from proprio.sensing.clearance import SHOES_TOUCH_M
from proprio.tasks.terms.base import (
    CostUndefinedError,
    FieldDef,
    ResolveContext,
    Row,
    Term,
    TermPlot,
    sqrt_weight,
)
from proprio.tasks.values import ExprValue, NonNegative

if TYPE_CHECKING:
    from proprio.sensing.measurement import Measurement
    from proprio.tasks.plan import MirrorRule

__all__ = [
    "CLEARANCE",
    "GAP_PLOT",
    "MAX_SHOE_GAP_M",
    "ClearanceSpec",
    "ClearanceTerm",
    "logged_gap_mm",
]

#: A min_shoe_gap above this (m) is surely a unit mistake (mm for m).
MAX_SHOE_GAP_M = 0.1
#: Metres to millimetres (the plot's unit).
_MM_PER_M = 1000.0


@dataclass(frozen=True)
class ClearanceSpec:
    """The gap (m) the two shoe plates should keep, and the term's weight (1/m^2)."""

    term: ClassVar[str] = "clearance"
    min_gap_m: float
    weight: float


def logged_gap_mm(row: Mapping[str, Any]) -> float | None:
    """The plate gap (mm) of one logged search, or None when the row has none."""
    gap = (row.get("measurement") or {}).get("shoe_gap_m")
    return None if not isinstance(gap, int | float) else _MM_PER_M * float(gap)


#: The gap over a run's searches, with the touching line (the run's ``<task>_gap.png``).
GAP_PLOT = TermPlot(
    figure="gap",
    title="gap between the shoe plates",
    ylabel="gap [mm]",
    label="gap between the shoe plates",
    value=logged_gap_mm,
    reference=_MM_PER_M * SHOES_TOUCH_M,
    reference_label="touching: a foot pressed here cannot slide",
)


class ClearanceTerm(Term):
    """The gap's deficit below ``min_shoe_gap``, weighted: one row."""

    name = "clearance"
    weight_key = "clearance"
    plot = GAP_PLOT

    def weight_field(self) -> FieldDef:
        return (
            NonNegative | None,
            Field(
                default=None,
                description="weight of the shoe-clearance term, 1/m^2 (see min_shoe_gap)",
            ),
        )

    def setting_fields(self) -> dict[str, FieldDef]:
        return {
            "min_shoe_gap": (
                ExprValue | None,
                Field(
                    default=None,
                    description="metres the two shoe plates should keep between them, as vision "
                    "measures them (sensing.clearance), weighted by weights.clearance: a foot "
                    "pressed against the other shoe hangs on it and cannot slide; the term is "
                    "zero while the gap is wider",
                ),
            )
        }

    def weight(self, weights: Mapping[str, Any]) -> float:
        return float(weights.get("clearance", 0.0))

    def resolve(
        self, values: Mapping[str, Any], weights: Mapping[str, Any], ctx: ResolveContext
    ) -> ClearanceSpec | None:
        raw = values.get("min_shoe_gap")
        if raw is None:
            return None
        gap = ctx.number(raw, "min_shoe_gap")
        if not 0.0 <= gap < MAX_SHOE_GAP_M:
            raise ctx.error(
                f"a shoe gap is metres between the plates, 0 <= gap < {MAX_SHOE_GAP_M} m",
                raw,
                "min_shoe_gap",
            )
        if self.weight(weights) <= 0.0:
            raise ctx.error(
                "min_shoe_gap needs weights.clearance > 0 (the weight of the term)",
                raw,
                "min_shoe_gap",
            )
        return ClearanceSpec(min_gap_m=gap, weight=self.weight(weights))

    def resolve_mirror(
        self,
        original: ClearanceSpec | None,
        stated: Mapping[str, Any],
        inherited: Mapping[str, Any],
        weights: Mapping[str, Any],
        ctx: ResolveContext,
        rule: MirrorRule,
    ) -> ClearanceSpec | None:
        # the gap is symmetric: the mirror keeps the original's (or states its own)
        return self.resolve(inherited, weights, ctx)

    def mirror(self, spec: ClearanceSpec, rule: MirrorRule) -> ClearanceSpec:
        return spec

    def residual(self, spec: ClearanceSpec, measurement: Measurement) -> tuple[np.ndarray, float]:
        gap = measurement.shoe_gap_m
        if gap is None:
            raise CostUndefinedError(
                "the objective has a clearance term but the measurement has no shoe gap"
            )
        deficit = max(0.0, spec.min_gap_m - float(gap))
        return np.array([sqrt_weight(spec.weight) * deficit]), deficit

    def rows(self, spec: ClearanceSpec) -> list[Row]:
        return [("clearance", 0, sqrt_weight(spec.weight))]


#: The shoe-clearance term.
CLEARANCE = ClearanceTerm()
