"""The objective of one transition (Eq. 1) from a measurement.

    f(q) = 1/2 ( ||C - C_d||^2_wc + sum_{j in targets} ||P[j] - P_d[j]||^2_wp )

with weighted norms ``||e||^2_w = sum_i w_i e_i^2``, plus, when the objective
has ``load_targets``, ``w_load * (F_j / F - l_j)^2`` per targeted shoe j (the
share of the GRF it carries; measured by the shoes, no model), and, when it has a
``torso_target_rad``, the torso's roll and pitch error from the inertial unit
(weights ``w_torso``).  The *residual* is the vector ``r = sqrt(w) * e`` over
every term of the objective, so that ``f = 1/2 r.r`` (the CoP's x, y first
when the objective has a CoP term, then x, y, z, alpha, beta, gamma of each
targeted foot in ``SIDES`` order, then the load shares in ``SIDES`` order,
then torso roll, pitch, then the posture joints in the objective's order, then the
shoe-clearance term).
Angle errors are wrapped to [-pi, pi).

Everything is in the floating base of ``objective.base_side``; the
measurement must be expressed in the same base.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from proprio.contracts import SIDES, Side
from proprio.errors import ProprioError
from proprio.sensing.measurement import Measurement
from proprio.tasks.plan import Objective

__all__ = [
    "M_TO_MM",
    "CostBreakdown",
    "CostUndefinedError",
    "cost",
    "evaluate",
    "residual",
    "wrap_angle",
]

#: Metres to millimetres.
M_TO_MM = 1000.0
#: Number of position components of a foot pose (x, y, z).
_POSITION_DIM = 3


class CostUndefinedError(ProprioError, ValueError):
    """Eq. 1 cannot be evaluated: a term's measurement is missing, or the
    measurement is in another floating base than the objective."""


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Wrap angles (rad) to [-pi, pi)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class CostBreakdown:
    """Eq. 1 evaluated: the cost, the weighted residual and the raw errors.

    ``cop_error_m`` is C - C_d (m) or None without a CoP term;
    ``foot_errors`` maps each targeted side to P - P_d (m, m, m, rad, rad, rad);
    ``torso_error_rad`` is the torso's (roll, pitch) error, or None without that term;
    ``load_errors`` maps each side with a load target to its share minus the target.
    """

    cost: float
    residual: np.ndarray
    cop_error_m: np.ndarray | None
    foot_errors: dict[Side, np.ndarray] = field(default_factory=dict)
    torso_error_rad: np.ndarray | None = None
    load_errors: dict[Side, float] = field(default_factory=dict)

    @property
    def cop_error_mm(self) -> float | None:
        """|C - C_d| in millimetres, None without a CoP term."""
        if self.cop_error_m is None:
            return None
        return float(np.linalg.norm(self.cop_error_m) * M_TO_MM)

    @property
    def foot_error_mm(self) -> float | None:
        """Largest foot position error |p - p_d| (x, y, z) in millimetres."""
        if not self.foot_errors:
            return None
        return float(
            max(np.linalg.norm(e[:_POSITION_DIM]) for e in self.foot_errors.values()) * M_TO_MM
        )


def _sqrt_weights(w: tuple[float, ...], what: str) -> np.ndarray:
    arr = np.asarray(w, dtype=float)
    if np.any(~np.isfinite(arr)) or np.any(arr < 0.0):
        raise CostUndefinedError(f"{what} weights must be finite and >= 0, got {list(w)}")
    return np.sqrt(arr)


def evaluate(measurement: Measurement, objective: Objective) -> CostBreakdown:
    """Eq. 1 of ``measurement`` against ``objective``.

    Raises :class:`CostUndefinedError` when the objective has a CoP term but
    the CoP is undefined, a targeted foot has no pose, it has a torso term
    but the measurement no inertial-unit reading, or the measurement's
    floating base is not the objective's.
    """
    if measurement.base_side != objective.base_side:
        raise CostUndefinedError(
            f"measurement is in the {measurement.base_side} floating base, "
            f"the objective in the {objective.base_side} one"
        )
    parts: list[np.ndarray] = []
    cop_error: np.ndarray | None = None
    if objective.cop_target_m is not None:
        if measurement.cop_base is None:
            why = measurement.cop_undefined_reason or "no reason given"
            raise CostUndefinedError(
                f"the objective has a CoP term but the CoP is undefined: {why}"
            )
        cop_error = np.asarray(measurement.cop_base, dtype=float)[:2] - np.asarray(
            objective.cop_target_m, dtype=float
        )
        parts.append(_sqrt_weights(objective.w_c, "w_c") * cop_error)
    foot_errors: dict[Side, np.ndarray] = {}
    sqrt_wp = _sqrt_weights(objective.w_p, "w_p")
    for side in SIDES:
        if side not in objective.feet_targets:
            continue
        if side not in measurement.feet_base:
            raise CostUndefinedError(f"the objective targets the {side} foot but it has no pose")
        err = np.asarray(measurement.feet_base[side], dtype=float)[:6] - np.asarray(
            objective.feet_targets[side], dtype=float
        )
        err[_POSITION_DIM:] = wrap_angle(err[_POSITION_DIM:])
        foot_errors[side] = err
        parts.append(sqrt_wp * err)
    load_errors: dict[Side, float] = {}
    if objective.load_targets:
        total = float(measurement.grf_n)
        if total <= 0.0:
            raise CostUndefinedError("the objective has a load term but the shoes carry no load")
        sqrt_wl = float(np.sqrt(max(objective.w_load, 0.0)))
        for side in SIDES:
            if side in objective.load_targets:
                share = float(measurement.grf_side_n[side]) / total
                load_errors[side] = share - objective.load_targets[side]
                parts.append(np.array([sqrt_wl * load_errors[side]]))
    torso_error: np.ndarray | None = None
    if objective.torso_target_rad is not None:
        if measurement.torso_tilt_rad is None:
            raise CostUndefinedError(
                "the objective has a torso term but the measurement has no inertial-unit reading"
            )
        torso_error = wrap_angle(
            np.asarray(measurement.torso_tilt_rad, dtype=float)
            - np.asarray(objective.torso_target_rad, dtype=float)
        )
        parts.append(_sqrt_weights(objective.w_torso, "w_torso") * torso_error)
    if objective.posture_targets:
        joints = measurement.joints_rad
        missing = [j for j in objective.posture_targets if joints is None or j not in joints]
        if missing:
            raise CostUndefinedError(
                f"the objective has a posture term but the measurement has no reading of "
                f"{', '.join(missing)}"
            )
        assert joints is not None
        sqrt_wq = float(np.sqrt(max(objective.w_posture, 0.0)))
        parts.append(
            np.array(
                [sqrt_wq * (float(joints[j]) - q) for j, q in objective.posture_targets.items()]
            )
        )
    if objective.min_shoe_gap_m is not None:
        gap = measurement.extra.get("shoe_gap_m")
        if gap is None:
            raise CostUndefinedError(
                "the objective has a clearance term but the measurement has no shoe gap"
            )
        sqrt_wg = float(np.sqrt(max(objective.w_clearance, 0.0)))
        parts.append(np.array([sqrt_wg * max(0.0, objective.min_shoe_gap_m - float(gap))]))
    r = np.concatenate(parts) if parts else np.zeros(0)
    return CostBreakdown(
        cost=float(0.5 * r @ r),
        residual=r,
        cop_error_m=cop_error,
        foot_errors=foot_errors,
        torso_error_rad=torso_error,
        load_errors=load_errors,
    )


def cost(measurement: Measurement, objective: Objective) -> float:
    """f of Eq. 1 (dimensionless: weights carry 1/m^2 and 1/rad^2)."""
    return evaluate(measurement, objective).cost


def residual(measurement: Measurement, objective: Objective) -> np.ndarray:
    """The weighted residual r with f = 1/2 r.r (see the module docstring)."""
    return evaluate(measurement, objective).residual
