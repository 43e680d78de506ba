"""The load-share term (a plug-in): w_load * e_j^2 per targeted shoe j,

e_j = F_j / F - l_j, or e_j = max(0, F_j / F - l_j) where the targets are
ceilings (``at_most: true``).

F_j is the vertical force shoe j carries, F the total (the shoes measure
both, no model); l_j the transition's ``load`` target.  In double support
many force splits give the same CoP, so "shift the weight onto the right
foot" is only said by the split itself.  ``at_most: true`` makes each target
a ceiling: a shoe that carries less costs nothing (a weight shift's free
foot may end lighter than planned; the CoP says where the weight is).  A
reflection swaps the shoes; a share is a share on either side.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import Field

from proprio.contracts import SIDES, Side
from proprio.tasks.mirroring import mirror_side, other_side
from proprio.tasks.terms.base import (
    CostUndefinedError,
    FieldDef,
    ResolveContext,
    Row,
    Term,
    sqrt_weight,
)
from proprio.tasks.values import ExprValue, NonNegative, StrictModel

if TYPE_CHECKING:
    from proprio.sensing.measurement import Measurement
    from proprio.tasks.plan import MirrorRule

__all__ = ["LOAD", "LoadSpec", "LoadTargets", "LoadTerm"]

#: Prefix of the term's residual-row keys (``load:left``).
_KEY = "load:"


class LoadTargets(StrictModel):
    """Share of the total GRF a shoe should carry (fractions, 0..1)."""

    left: ExprValue | None = Field(default=None, description="the left shoe's share, 0..1")
    right: ExprValue | None = Field(default=None, description="the right shoe's share, 0..1")
    at_most: bool = Field(
        default=False,
        description="each share is a ceiling: a shoe that carries less costs nothing and "
        "meets the goal",
    )


@dataclass(frozen=True)
class LoadSpec:
    """Side -> the share of the GRF its shoe should carry (0..1), and the weight of each.

    ``at_most``: each share is a ceiling (a shoe below it has error 0).
    """

    term: ClassVar[str] = "load"
    targets: dict[Side, float]
    weight: float
    at_most: bool = False


class LoadTerm(Term):
    """share - target of each targeted shoe, weighted: one row per shoe in ``SIDES`` order."""

    name = "load"
    weight_key = "load"
    builtin_weight = 100.0

    def weight_field(self) -> FieldDef:
        return (
            NonNegative | None,
            Field(
                default=None, description="weight of each load-share term (per unit share squared)"
            ),
        )

    def item_fields(self) -> dict[str, FieldDef]:
        return {
            "load": (
                LoadTargets | None,
                Field(
                    default=None,
                    description="share of the GRF each shoe should carry (0..1), e.g. "
                    "{left: 0.05} to unload the left foot before sliding it; weighted by "
                    "weights.load",
                ),
            )
        }

    def weight(self, weights: Mapping[str, Any]) -> float:
        return float(weights.get("load", 0.0))

    def resolve(
        self, values: Mapping[str, Any], weights: Mapping[str, Any], ctx: ResolveContext
    ) -> LoadSpec | None:
        load = values.get("load")
        if load is None:
            return None
        targets: dict[Side, float] = {}
        for side in SIDES:
            raw = getattr(load, side)
            if raw is not None:
                share = ctx.number(raw, "load", side)
                if not 0.0 <= share <= 1.0:
                    raise ctx.error(
                        "a load share is a fraction of the GRF, between 0 and 1", raw, "load", side
                    )
                targets[side] = share
        if not targets:
            if load.at_most:
                raise ctx.error("a ceiling needs a shoe's share to bound", True, "load", "at_most")
            return None
        return LoadSpec(targets=targets, weight=self.weight(weights), at_most=bool(load.at_most))

    def mirror(self, spec: LoadSpec, rule: MirrorRule) -> LoadSpec:
        return replace(spec, targets={other_side(s): v for s, v in spec.targets.items()})

    def owns(self, key: str) -> bool:
        return key.startswith(_KEY)

    def source_row(self, key: str, component: int, rule: MirrorRule) -> tuple[str, float]:
        return _KEY + mirror_side(key[len(_KEY) :]), 1.0  # type: ignore[arg-type]

    def residual(
        self, spec: LoadSpec, measurement: Measurement
    ) -> tuple[np.ndarray, dict[Side, float]]:
        total = float(measurement.grf_n)
        if total <= 0.0:
            raise CostUndefinedError("the objective has a load term but the shoes carry no load")
        sqrt_wl = sqrt_weight(spec.weight)
        errors: dict[Side, float] = {}
        rows: list[float] = []
        for side in SIDES:
            if side in spec.targets:
                share = float(measurement.grf_side_n[side]) / total
                error = share - spec.targets[side]
                errors[side] = max(0.0, error) if spec.at_most else error
                rows.append(sqrt_wl * errors[side])
        return np.array(rows), errors

    def rows(self, spec: LoadSpec) -> list[Row]:
        w = sqrt_weight(spec.weight)
        return [(f"{_KEY}{side}", 0, w) for side in SIDES if side in spec.targets]


#: The load-share term.
LOAD = LoadTerm()
