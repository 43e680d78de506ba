"""The posture term (a plug-in): w_posture * (q_j - q_d,j)^2 per targeted joint j.

q_j is joint j's measured reading.  When many joints serve few goals (ten
leg joints for a slide), the spare freedom drifts: the slides of a
double-support walk straighten the legs a little at every step.  A posture
target keeps a joint near an angle.  A reflection renames the joints and
negates roll and yaw joints (the mirror rule).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Annotated, Any, ClassVar

import numpy as np
from pydantic import Field

from proprio.tasks.mirroring import mirror_joint_name, mirror_posture, mirror_sign
from proprio.tasks.terms.base import (
    CostUndefinedError,
    FieldDef,
    ResolveContext,
    Row,
    Term,
    sqrt_weight,
)
from proprio.tasks.values import ExprValue, NonNegative

if TYPE_CHECKING:
    from proprio.sensing.measurement import Measurement
    from proprio.tasks.plan import MirrorRule

__all__ = ["POSTURE", "PostureSpec", "PostureTerm"]

#: Prefix of the term's residual-row keys (``posture:RKneePitch``).
_KEY = "posture:"


@dataclass(frozen=True)
class PostureSpec:
    """Joint -> the angle (rad) its reading should stay near, and the weight of each (1/rad^2)."""

    term: ClassVar[str] = "posture"
    targets: dict[str, float]
    weight: float


class PostureTerm(Term):
    """reading - target of each joint, weighted: one row per joint in the task's order."""

    name = "posture"
    weight_key = "posture"
    builtin_weight = 0.0
    reads = frozenset({"joints_rad"})

    def weight_field(self) -> FieldDef:
        return (
            NonNegative | None,
            Field(default=None, description="weight of each joint of the posture term, 1/rad^2"),
        )

    def setting_fields(self) -> dict[str, FieldDef]:
        return {
            "posture": (
                dict[str, ExprValue] | list[Annotated[str, Field(min_length=1)]] | None,
                Field(
                    default=None,
                    description="joint -> angle (rad) its measured reading should stay near, "
                    "weighted by weights.posture: e.g. {LKneePitch: 0.7, RKneePitch: 0.7} keeps "
                    "redundant leg joints from straightening the legs step by step; a list of "
                    "joints, e.g. [RKneePitch], keeps each near its start posture angle; a "
                    "mirror mirrors it",
                ),
            )
        }

    def weight(self, weights: Mapping[str, Any]) -> float:
        return float(weights.get("posture", 0.0))

    def resolve(
        self, values: Mapping[str, Any], weights: Mapping[str, Any], ctx: ResolveContext
    ) -> PostureSpec | None:
        targets: dict[str, float] = {}
        raw = values.get("posture") or {}
        if isinstance(raw, list):
            # joints kept near their start posture angles
            for i, joint in enumerate(raw):
                ctx.joint(joint, "posture", i)
                angle = ctx.start_angle(joint)
                if angle is None:
                    raise ctx.error(
                        f"{joint} is not in the start posture, so it has no angle to stay near",
                        joint,
                        "posture",
                        i,
                    )
                targets[joint] = angle
            raw = {}
        for joint, value in raw.items():
            ctx.joint(joint, "posture", joint)
            targets[joint] = ctx.number(value, "posture", joint)
        if not targets:
            return None
        return PostureSpec(targets=targets, weight=self.weight(weights))

    def mirror(self, spec: PostureSpec, rule: MirrorRule) -> PostureSpec:
        return replace(spec, targets=mirror_posture(spec.targets, rule))

    def owns(self, key: str) -> bool:
        return key.startswith(_KEY)

    def source_row(self, key: str, component: int, rule: MirrorRule) -> tuple[str, float]:
        joint = key[len(_KEY) :]
        # a mirrored roll/yaw joint reads the negated angle
        return _KEY + mirror_joint_name(joint, rule), -1.0 if mirror_sign(joint, rule) < 0 else 1.0

    def residual(self, spec: PostureSpec, measurement: Measurement) -> tuple[np.ndarray, None]:
        joints = measurement.joints_rad
        missing = [j for j in spec.targets if joints is None or j not in joints]
        if missing:
            raise CostUndefinedError(
                f"the objective has a posture term but the measurement has no reading of "
                f"{', '.join(missing)}"
            )
        assert joints is not None
        sqrt_wq = sqrt_weight(spec.weight)
        return np.array([sqrt_wq * (float(joints[j]) - q) for j, q in spec.targets.items()]), None

    def rows(self, spec: PostureSpec) -> list[Row]:
        w = sqrt_weight(spec.weight)
        return [(f"{_KEY}{joint}", 0, w) for joint in spec.targets]


#: The posture term.
POSTURE = PostureTerm()
