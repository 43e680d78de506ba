"""The objective of one transition (Eq. 1) from a measurement.

    f(q) = 1/2 ( ||C - C_d||^2_wc + sum_{j in targets} ||P[j] - P_d[j]||^2_wp + ... )

with weighted norms ``||e||^2_w = sum_i w_i e_i^2``: the paper's CoP and
foot-pose terms, plus whatever plug-in terms the objective has (the load
share of a shoe, the torso tilt, a posture, the shoe clearance; each is one
module of :mod:`proprio.tasks.terms`).  The *residual* is the vector
``r = sqrt(w) * e`` over every term of the objective, so that ``f = 1/2 r.r``,
its rows in the order of :data:`proprio.tasks.terms.TERMS` (the CoP's x, y
first, then x, y, z, alpha, beta, gamma of each targeted foot in ``SIDES``
order, then the load shares in ``SIDES`` order, then torso roll, pitch, then
the posture joints in the objective's order, then the shoe-clearance term;
:func:`proprio.tasks.terms.residual_layout` names them).  Angle errors are
wrapped to [-pi, pi).

Everything is in the floating base of ``objective.base_side``; the
measurement must be expressed in the same base.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from proprio.contracts import Side
from proprio.sensing.measurement import Measurement
from proprio.tasks.plan import Objective
from proprio.tasks.terms import CostUndefinedError, terms_of, wrap_angle
from proprio.tasks.terms.feet import POSITION_DIM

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


@dataclass(frozen=True)
class CostBreakdown:
    """Eq. 1 evaluated: the cost, the weighted residual and the raw errors.

    ``cop_error_m`` is C - C_d (m) or None without a CoP term;
    ``foot_errors`` maps each targeted side to P - P_d (m, m, m, rad, rad, rad);
    ``torso_error_rad`` is the torso's (roll, pitch) error, or None without that term;
    ``load_errors`` maps each side with a load target to its share minus the target;
    ``errors`` maps every term the objective has to its raw error (the same
    values, by term name, and those of the other terms).
    """

    cost: float
    residual: np.ndarray
    cop_error_m: np.ndarray | None
    foot_errors: dict[Side, np.ndarray] = field(default_factory=dict)
    torso_error_rad: np.ndarray | None = None
    load_errors: dict[Side, float] = field(default_factory=dict)
    errors: Mapping[str, Any] = field(default_factory=dict)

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
            max(np.linalg.norm(e[:POSITION_DIM]) for e in self.foot_errors.values()) * M_TO_MM
        )


def evaluate(measurement: Measurement, objective: Objective) -> CostBreakdown:
    """Eq. 1 of ``measurement`` against ``objective``.

    Raises :class:`CostUndefinedError` when the measurement's floating base
    is not the objective's, or when it lacks what one of the objective's
    terms reads (the CoP is undefined, a targeted foot has no pose, there
    is no inertial-unit reading, ...).
    """
    if measurement.base_side != objective.base_side:
        raise CostUndefinedError(
            f"measurement is in the {measurement.base_side} floating base, "
            f"the objective in the {objective.base_side} one"
        )
    parts: list[np.ndarray] = []
    errors: dict[str, Any] = {}
    for term, spec in terms_of(objective):
        rows, error = term.residual(spec, measurement)
        parts.append(rows)
        errors[term.name] = error
    r = np.concatenate(parts) if parts else np.zeros(0)
    return CostBreakdown(
        cost=float(0.5 * r @ r),
        residual=r,
        cop_error_m=errors.get("cop"),
        foot_errors=errors.get("feet", {}),
        torso_error_rad=errors.get("torso"),
        load_errors=errors.get("load", {}),
        errors=errors,
    )


def cost(measurement: Measurement, objective: Objective) -> float:
    """f of Eq. 1 (dimensionless: weights carry 1/m^2 and 1/rad^2)."""
    return evaluate(measurement, objective).cost


def residual(measurement: Measurement, objective: Objective) -> np.ndarray:
    """The weighted residual r with f = 1/2 r.r (see the module docstring)."""
    return evaluate(measurement, objective).residual
