"""The foot-pose term of Eq. 1 (core): sum_j ||P[j] - P_d[j]||^2_wp.

P[j] is foot j's measured pose [x, y, z, roll, pitch, yaw] in the floating
base (vision), P_d[j] the transition's ``feet`` target; angle errors are
wrapped to [-pi, pi).  A reflection in the sagittal plane swaps the feet and
negates y, roll and yaw.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Annotated, Any, ClassVar

import numpy as np
from pydantic import AfterValidator, Field

from proprio.contracts import SIDES, Side
from proprio.tasks.mirroring import mirror_foot_target, mirror_side, other_side
from proprio.tasks.terms.base import (
    CostUndefinedError,
    FieldDef,
    ResolveContext,
    Row,
    Term,
    sqrt_weights,
    wrap_angle,
)
from proprio.tasks.values import ExprValue, NonNegative, StrictModel

if TYPE_CHECKING:
    from proprio.sensing.measurement import Measurement
    from proprio.tasks.plan import MirrorRule

__all__ = ["FEET", "FeetSpec", "FeetTargets", "FeetTerm", "FootTarget"]

#: Number of position components of a foot pose (x, y, z).
POSITION_DIM = 3
#: Components of a foot pose (x, y, z, roll, pitch, yaw).
POSE_DIM = 6
#: Pose components a sagittal reflection negates (y, roll, yaw).
_MIRROR_NEGATED = (1, 3, 5)

Pose = tuple[float, float, float, float, float, float]


def _foot_target(value: list[float | str]) -> list[float | str]:
    if len(value) not in (POSITION_DIM, POSE_DIM):
        raise ValueError(
            f"a foot target is [x, y, z] or [x, y, z, roll, pitch, yaw], got {len(value)} values"
        )
    return value


FootTarget = Annotated[
    list[ExprValue],
    AfterValidator(_foot_target),
    Field(
        description="[x, y, z] (m) or [x, y, z, roll, pitch, yaw] (m, rad) in the floating "
        "base; angles default to 0",
        json_schema_extra={"minItems": POSITION_DIM, "maxItems": POSE_DIM},
    ),
]


class FeetTargets(StrictModel):
    """Foot-pose targets; a side left out has no foot term in the cost."""

    left: FootTarget | None = Field(default=None, description="the left foot's target pose")
    right: FootTarget | None = Field(default=None, description="the right foot's target pose")


@dataclass(frozen=True)
class FeetSpec:
    """Side -> target pose [x, y, z, roll, pitch, yaw] (m, rad), and the six weights
    (1/m^2 for x, y, z; 1/rad^2 for the angles) every targeted foot shares."""

    term: ClassVar[str] = "feet"
    targets: dict[Side, Pose]
    weight: Pose


class FeetTerm(Term):
    """P - P_d of each targeted foot, weighted: six rows per foot in ``SIDES`` order."""

    name = "feet"
    weight_key = "foot"
    builtin_weight = [1.0e4, 1.0e4, 1.0e4, 1.0e3, 1.0e3, 1.0e3]

    def weight_field(self) -> FieldDef:
        return (
            tuple[NonNegative, NonNegative, NonNegative, NonNegative, NonNegative, NonNegative]
            | None,
            Field(
                default=None,
                description="[x, y, z, roll, pitch, yaw] weights of each foot term, "
                "1/m^2 for positions and 1/rad^2 for angles",
            ),
        )

    def item_fields(self) -> dict[str, FieldDef]:
        return {"feet": (FeetTargets, Field(default_factory=FeetTargets))}

    def weight(self, weights: Mapping[str, Any]) -> Pose:
        return tuple(weights["foot"])  # type: ignore[return-value]

    def resolve(
        self, values: Mapping[str, Any], weights: Mapping[str, Any], ctx: ResolveContext
    ) -> FeetSpec | None:
        feet = values.get("feet")
        targets: dict[Side, Pose] = {}
        for side in SIDES:
            raw = None if feet is None else getattr(feet, side)
            if raw is not None:
                vals = [ctx.number(v, "feet", side, i) for i, v in enumerate(raw)]
                vals += [0.0] * (POSE_DIM - len(vals))
                targets[side] = tuple(vals)  # type: ignore[assignment]
        if not targets:
            return None
        return FeetSpec(targets=targets, weight=self.weight(weights))

    def mirror(self, spec: FeetSpec, rule: MirrorRule) -> FeetSpec:
        return replace(
            spec,
            targets={other_side(side): mirror_foot_target(t) for side, t in spec.targets.items()},
        )

    def owns(self, key: str) -> bool:
        return key in SIDES

    def source_row(self, key: str, component: int, rule: MirrorRule) -> tuple[str, float]:
        sign = -1.0 if component in _MIRROR_NEGATED else 1.0
        return mirror_side(key), sign  # type: ignore[arg-type]

    def residual(
        self, spec: FeetSpec, measurement: Measurement
    ) -> tuple[np.ndarray, dict[Side, np.ndarray]]:
        sqrt_wp = sqrt_weights(spec.weight, "w_p")
        errors: dict[Side, np.ndarray] = {}
        parts: list[np.ndarray] = []
        for side in SIDES:
            if side not in spec.targets:
                continue
            if side not in measurement.feet_base:
                raise CostUndefinedError(
                    f"the objective targets the {side} foot but it has no pose"
                )
            err = np.asarray(measurement.feet_base[side], dtype=float)[:POSE_DIM] - np.asarray(
                spec.targets[side], dtype=float
            )
            err[POSITION_DIM:] = wrap_angle(err[POSITION_DIM:])
            errors[side] = err
            parts.append(sqrt_wp * err)
        return (np.concatenate(parts) if parts else np.zeros(0)), errors

    def rows(self, spec: FeetSpec) -> list[Row]:
        out: list[Row] = []
        for side in SIDES:
            if side in spec.targets:
                out += [(side, c, float(np.sqrt(spec.weight[c]))) for c in range(POSE_DIM)]
        return out


#: The foot-pose term.
FEET = FeetTerm()
