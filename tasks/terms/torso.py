"""The torso-tilt term (a plug-in): the torso's roll and pitch error from the inertial unit.

With both feet down the searched joints are redundant (six pitch joints move
one foot in x), and nothing else in Eq. 1 sees the torso lean, which then
drifts from step to step.  The target is [roll, pitch] as the robot's
inertial unit reports it (e.g. the standing tilt measured at start); errors
are wrapped to [-pi, pi).  A reflection negates the roll.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import Field

from proprio.tasks.terms.base import (
    CostUndefinedError,
    FieldDef,
    ResolveContext,
    Row,
    Term,
    sqrt_weights,
    wrap_angle,
)
from proprio.tasks.values import ExprValue, NonNegative

if TYPE_CHECKING:
    from proprio.sensing.measurement import Measurement
    from proprio.tasks.plan import MirrorRule

__all__ = ["TORSO", "TorsoSpec", "TorsoTerm"]


@dataclass(frozen=True)
class TorsoSpec:
    """The torso's [roll, pitch] target (rad) and its weights [w_roll, w_pitch] (1/rad^2)."""

    term: ClassVar[str] = "torso"
    target_rad: tuple[float, float]
    weight: tuple[float, float]


class TorsoTerm(Term):
    """tilt - target, weighted: two rows (roll, pitch)."""

    name = "torso"
    weight_key = "torso"
    builtin_weight = [1.0e3, 1.0e3]

    def weight_field(self) -> FieldDef:
        return (
            tuple[NonNegative, NonNegative] | None,
            Field(default=None, description="[w_roll, w_pitch] of the torso-tilt term, 1/rad^2"),
        )

    def setting_fields(self) -> dict[str, FieldDef]:
        return {
            "torso": (
                tuple[ExprValue, ExprValue] | None,
                Field(
                    default=None,
                    description="torso [roll, pitch] target, rad, as the robot's inertial unit "
                    "reports it (e.g. the standing tilt, {measure: torso_pitch}): keeps "
                    "redundant joints from leaning the robot over; weighted by weights.torso; "
                    "a mirror negates the roll",
                ),
            )
        }

    def weight(self, weights: Mapping[str, Any]) -> tuple[float, float]:
        return tuple(weights["torso"])  # type: ignore[return-value]

    def resolve(
        self, values: Mapping[str, Any], weights: Mapping[str, Any], ctx: ResolveContext
    ) -> TorsoSpec | None:
        raw = values.get("torso")
        if raw is None:
            return None
        target = (ctx.number(raw[0], "torso", 0), ctx.number(raw[1], "torso", 1))
        return TorsoSpec(target_rad=target, weight=self.weight(weights))

    def mirror(self, spec: TorsoSpec, rule: MirrorRule) -> TorsoSpec:
        roll, pitch = spec.target_rad
        # 0.0 - roll, not -roll: a zero target stays 0.0 (not -0.0) in a mirrored plan
        return replace(spec, target_rad=(0.0 - roll, pitch))

    def source_row(self, key: str, component: int, rule: MirrorRule) -> tuple[str, float]:
        return key, -1.0 if component == 0 else 1.0

    def residual(self, spec: TorsoSpec, measurement: Measurement) -> tuple[np.ndarray, np.ndarray]:
        if measurement.torso_tilt_rad is None:
            raise CostUndefinedError(
                "the objective has a torso term but the measurement has no inertial-unit reading"
            )
        error = wrap_angle(
            np.asarray(measurement.torso_tilt_rad, dtype=float)
            - np.asarray(spec.target_rad, dtype=float)
        )
        return sqrt_weights(spec.weight, "w_torso") * error, error

    def rows(self, spec: TorsoSpec) -> list[Row]:
        return [("torso", c, float(np.sqrt(spec.weight[c]))) for c in range(2)]


#: The torso-tilt term.
TORSO = TorsoTerm()
