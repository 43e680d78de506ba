"""Safety of commands and of measurements.

Commands: every posture the search sends is first bounded to within
``max_step_rad`` of the current base point (per joint; the "per-search step
bound") and then clipped to the joint limits the robot reports.  The base
point itself is inside the limits, so the result satisfies both.

Measurements: a search is aborted (:class:`SafetyAbort`) when the torso tilt
exceeds :data:`FALL_TILT_RAD` (the robot is falling), the CoP is undefined
(the shoes carry no load), or the support foot of the floating base carries
less than :data:`MIN_SUPPORT_LOAD_N`.  Checks run in that order, so the most
telling reason is reported.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from proprio.contracts import FALL_TILT_RAD, ImuSample, JointLimit, Side
from proprio.errors import ProprioError, UserError
from proprio.sensing.measurement import Measurement

__all__ = [
    "FALL_TILT_RAD",
    "MIN_SUPPORT_LOAD_N",
    "SafetyAbort",
    "UnknownJointError",
    "bound_step",
    "check_cop",
    "check_measurement",
    "check_support",
    "check_tilt",
    "clamp_to_limits",
    "safe_targets",
    "tilt_rad",
]

#: Least vertical load the support foot must carry (N; NAO weighs about 53 N).
MIN_SUPPORT_LOAD_N = 5.0


class SafetyAbort(UserError, RuntimeError):  # noqa: N818 -- the name the design uses
    """The search must stop; ``kind`` is "fallen", "cop_undefined" or
    "support_unloaded" and ``reason`` says what was measured."""

    def __init__(self, kind: str, reason: str):
        self.kind, self.reason = kind, reason
        super().__init__(f"{kind}: {reason}")


class UnknownJointError(ProprioError, KeyError):
    """A posture names a joint the robot does not report limits for."""


def clamp_to_limits(
    targets: Mapping[str, float], limits: Mapping[str, JointLimit]
) -> tuple[dict[str, float], tuple[str, ...]]:
    """Clip every target into its joint's limits; returns (targets, clipped joints)."""
    out: dict[str, float] = {}
    clipped: list[str] = []
    for name, q in targets.items():
        if name not in limits:
            raise UnknownJointError(f"joint {name!r} has no reported limits")
        v = limits[name].clip(float(q))
        if v != float(q):
            clipped.append(name)
        out[name] = v
    return out, tuple(clipped)


def bound_step(
    targets: Mapping[str, float], base: Mapping[str, float], max_step_rad: float
) -> tuple[dict[str, float], tuple[str, ...]]:
    """Bound every target to within ``max_step_rad`` of ``base`` (joints absent
    from ``base`` are left as they are); returns (targets, bounded joints)."""
    if max_step_rad < 0.0:
        raise ValueError(f"max_step_rad must be >= 0, got {max_step_rad}")
    out: dict[str, float] = {}
    bounded: list[str] = []
    for name, q in targets.items():
        v = float(q)
        if name in base:
            b = float(base[name])
            v = min(max(v, b - max_step_rad), b + max_step_rad)
            if v != float(q):
                bounded.append(name)
        out[name] = v
    return out, tuple(bounded)


def safe_targets(
    targets: Mapping[str, float],
    base: Mapping[str, float],
    limits: Mapping[str, JointLimit],
    max_step_rad: float,
) -> tuple[dict[str, float], tuple[str, ...]]:
    """Step bound around ``base``, then joint limits; returns (targets, clamped joints)."""
    stepped, bounded = bound_step(targets, base, max_step_rad)
    clipped_targets, clipped = clamp_to_limits(stepped, limits)
    return clipped_targets, tuple(dict.fromkeys(bounded + clipped))


def tilt_rad(imu: ImuSample) -> float:
    """Angle between the torso's z axis and the vertical (rad), from AngleX/AngleY."""
    c = math.cos(imu.roll_rad) * math.cos(imu.pitch_rad)
    return math.acos(max(-1.0, min(1.0, c)))


def check_tilt(imu: ImuSample, max_tilt_rad: float = FALL_TILT_RAD) -> None:
    """Raise SafetyAbort("fallen") when the torso tilts more than ``max_tilt_rad``."""
    tilt = tilt_rad(imu)
    if tilt > max_tilt_rad:
        raise SafetyAbort(
            "fallen",
            f"torso tilt {math.degrees(tilt):.1f} deg exceeds {math.degrees(max_tilt_rad):.1f} deg "
            f"(roll {imu.roll_rad:+.3f} rad, pitch {imu.pitch_rad:+.3f} rad)",
        )


def check_cop(measurement: Measurement) -> None:
    """Raise SafetyAbort("cop_undefined") when the measurement has no CoP."""
    if measurement.cop_base is None:
        why = measurement.cop_undefined_reason or "no reason given"
        raise SafetyAbort("cop_undefined", f"CoP undefined: {why}")


def check_support(
    measurement: Measurement, base_side: Side, min_load_n: float = MIN_SUPPORT_LOAD_N
) -> None:
    """Raise SafetyAbort("support_unloaded") when the support foot carries too little."""
    load = float(measurement.grf_side_n.get(base_side, 0.0))
    if not load >= min_load_n:  # also catches NaN
        raise SafetyAbort(
            "support_unloaded",
            f"support ({base_side}) foot carries {load:.1f} N < {min_load_n:.1f} N",
        )


def check_measurement(
    measurement: Measurement,
    imu: ImuSample,
    base_side: Side,
    *,
    max_tilt_rad: float = FALL_TILT_RAD,
    min_support_load_n: float = MIN_SUPPORT_LOAD_N,
) -> None:
    """All measurement checks: tilt, then CoP defined, then support load."""
    check_tilt(imu, max_tilt_rad)
    check_cop(measurement)
    check_support(measurement, base_side, min_support_load_n)
