"""A model-based trust-region method on the measured residual (DFO-LS-like).

Why not DFO-LS itself: ``dfols.solve`` owns its loop and calls the objective
as a blocking function, while a search here is a sequence of tree leaves
ticked by the runner (move, settle, measure, possibly over seconds, with the
safety checks of every leaf).  This module keeps DFO-LS's ingredients as
pure functions the ``Update`` leaf calls once per trial:

- a linear model r(q) ~ r_k + J (q - q_k) of the weighted residual, fitted
  to the points measured so far (the first n forward-difference probes, then
  every trial, accepted or not), points far outside the trust radius
  down-weighted, directions no point spans kept from the previous model;
- the step d minimising |r_k + J d|^2 inside the box |d_j| <= radius
  intersected with the joint limits, so no trial is ever asked for outside
  the bounds;
- a model made in one contact state is not trusted in another: when an
  accepted step takes a foot's load share across a threshold (the foot
  turned free, or friction caught it; :func:`contact_changed`), the points
  are dropped and the model is probed afresh;
- acceptance by the ratio rho = (f(q_k) - f(q_k + d)) / (m(0) - m(d)) of
  actual to predicted decrease (m(d) = 1/2 |r_k + J d|^2), and the radius
  adapted by rho.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy.optimize import lsq_linear

from proprio.behaviours.optimizers.state import ModelPoint

__all__ = [
    "MIN_DISPLACEMENT_RAD",
    "ball_step",
    "box_step",
    "contact_changed",
    "fit_linear_model",
    "predicted_decrease",
    "step_bounds",
    "update_radius",
]

#: Points closer than this (rad, max-norm) to the base carry no slope information.
MIN_DISPLACEMENT_RAD = 1e-6
#: Relative Tikhonov weight pulling unspanned directions to the previous model.
PRIOR_WEIGHT = 1e-3
#: Relative weight of |d|^2 in the step problem (picks the shortest of equal steps).
STEP_REGULARISATION = 1e-6
#: Radius adaptation (rho thresholds and factors).
RHO_POOR, RHO_GOOD = 0.25, 0.75
SHRINK, GROW = 0.5, 2.0


def fit_linear_model(
    q0: np.ndarray,
    r0: np.ndarray,
    points: Sequence[ModelPoint],
    *,
    scale: float,
    prior: np.ndarray | None = None,
) -> np.ndarray:
    """J of the model r(q) ~ r0 + J (q - q0) by weighted least squares.

    Minimises sum_i w_i |r_i - r0 - J y_i|^2 + mu |J - prior|_F^2 with
    y_i = q_i - q0, w_i = min(1, (scale / |y_i|_inf)^2) (points beyond the
    trust radius ``scale`` count less) and a small mu, so the data decide
    every direction they span and ``prior`` (zeros without one) the rest.
    With n points spanning all joints and no prior this is the interpolation
    model (forward differences when the points are probes).
    """
    q0 = np.asarray(q0, dtype=float)
    r0 = np.asarray(r0, dtype=float)
    n, m = q0.size, r0.size
    P = np.zeros((m, n)) if prior is None else np.asarray(prior, dtype=float)
    if P.shape != (m, n):
        raise ValueError(f"prior is {P.shape}, the model is ({m}, {n})")
    rows_y, rows_r, weights = [], [], []
    for p in points:
        y = np.asarray(p.q, dtype=float) - q0
        size = float(np.max(np.abs(y))) if y.size else 0.0
        if size < MIN_DISPLACEMENT_RAD or np.asarray(p.r).shape != r0.shape:
            continue
        rows_y.append(y)
        rows_r.append(np.asarray(p.r, dtype=float) - r0)
        weights.append(min(1.0, (scale / size) ** 2) if scale > 0 else 1.0)
    if not rows_y:
        return P.copy()
    Y = np.array(rows_y)  # (k, n)
    R = np.array(rows_r)  # (k, m)
    w = np.array(weights)[:, None]
    mu = PRIOR_WEIGHT * float(np.mean(np.sum(Y**2, axis=1) * w[:, 0]))
    A = Y.T @ (w * Y) + mu * np.eye(n)
    B = Y.T @ (w * R) + mu * P.T  # (n, m)
    return np.linalg.solve(A, B).T


def step_bounds(
    q: np.ndarray, lower: np.ndarray, upper: np.ndarray, radius: float, margin: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Box of steps d: |d_j| <= radius and lower + margin <= q + d <= upper - margin."""
    q = np.asarray(q, dtype=float)
    lo = np.maximum(-radius, np.asarray(lower, dtype=float) + margin - q)
    hi = np.minimum(radius, np.asarray(upper, dtype=float) - margin - q)
    lo = np.minimum(lo, 0.0)  # a base point beyond a margin may stay where it is
    hi = np.maximum(hi, 0.0)
    return lo, hi


def box_step(J: np.ndarray, r: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """argmin_d |r + J d|^2 (+ a tiny |d|^2) subject to lo <= d <= hi.

    Joints with an empty range (lo = hi) stay put; the tiny regularisation
    keeps joints the model does not see from drifting to the box edge.
    """
    J = np.asarray(J, dtype=float)
    r = np.asarray(r, dtype=float)
    n = J.shape[1]
    d = np.zeros(n)
    free = (hi - lo) > 1e-12
    if not free.any():
        return d
    Jf = J[:, free]
    scale = max(float(np.max(np.sum(Jf**2, axis=0))), 1e-12)
    A = np.vstack([Jf, np.sqrt(STEP_REGULARISATION * scale) * np.eye(int(free.sum()))])
    b = np.concatenate([-r, np.zeros(int(free.sum()))])
    sol = lsq_linear(A, b, bounds=(lo[free], hi[free]), method="bvls")
    d[free] = np.clip(sol.x, lo[free], hi[free])
    return d


def _damped_box_step(
    J: np.ndarray, r: np.ndarray, lo: np.ndarray, hi: np.ndarray, mu: float
) -> np.ndarray:
    """argmin |r + J d|^2 + mu |d|^2 subject to lo <= d <= hi."""
    n = J.shape[1]
    d = np.zeros(n)
    free = (hi - lo) > 1e-12
    if not free.any():
        return d
    Jf = J[:, free]
    k = int(free.sum())
    A = np.vstack([Jf, np.sqrt(mu) * np.eye(k)])
    b = np.concatenate([-r, np.zeros(k)])
    sol = lsq_linear(A, b, bounds=(lo[free], hi[free]), method="bvls")
    d[free] = np.clip(sol.x, lo[free], hi[free])
    return d


def ball_step(
    J: np.ndarray, r: np.ndarray, radius: float, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """argmin |r + J d|^2 subject to |d|_2 <= radius and lo <= d <= hi.

    The box-constrained least-squares step when it is short enough; else the
    Levenberg-Marquardt path min |r + J d|^2 + mu |d|^2 (within the box) at
    the mu where |d|_2 reaches the radius (bisection on log mu; the length
    of that step falls as mu grows).  The Euclidean radius bounds the whole
    posture change, not each joint's: a step of many joints at once stays
    as gentle as a step of one.
    """
    J = np.asarray(J, dtype=float)
    r = np.asarray(r, dtype=float)
    d = box_step(J, r, lo, hi)
    if float(np.linalg.norm(d)) <= radius:
        return d
    scale = max(float(np.max(np.sum(J**2, axis=0))), 1e-12)
    lo_mu, hi_mu = 1e-10 * scale, 1e6 * scale
    best = _damped_box_step(J, r, lo, hi, hi_mu)
    for _ in range(40):
        mid = float(np.sqrt(lo_mu * hi_mu))
        trial = _damped_box_step(J, r, lo, hi, mid)
        if float(np.linalg.norm(trial)) <= radius:
            best, hi_mu = trial, mid
        else:
            lo_mu = mid
        if hi_mu / lo_mu < 1.01:
            break
    norm = float(np.linalg.norm(best))
    return best * (radius / norm) if norm > radius > 0.0 else best


def contact_changed(
    before: Mapping[str, float], after: Mapping[str, float], threshold: float
) -> bool:
    """True when some foot's load share is on the other side of ``threshold``.

    A lightly loaded foot is held by friction and every probe reads it as
    fixed; once it carries (almost) nothing it slides or hovers with the
    joints.  Slopes measured in one state mislead in the other: in the
    simulated walk a slide whose probes were taken with 11 % of the weight on
    the free foot kept a model in which no joint moves that foot, and after
    the foot unloaded the steps drove it 30 mm the wrong way.
    """
    if threshold <= 0.0:
        return False
    return any(
        (before[side] < threshold) != (after[side] < threshold) for side in before if side in after
    )


def predicted_decrease(J: np.ndarray, r: np.ndarray, d: np.ndarray) -> float:
    """m(0) - m(d) with m(d) = 1/2 |r + J d|^2."""
    r = np.asarray(r, dtype=float)
    rd = r + np.asarray(J, dtype=float) @ np.asarray(d, dtype=float)
    return float(0.5 * r @ r - 0.5 * rd @ rd)


def update_radius(radius: float, rho: float, step_inf: float, *, r_max: float) -> float:
    """The next trust radius after a trial with ratio ``rho`` and max-norm ``step_inf``.

    rho < 1/4 (poor or rejected): half the shorter of radius and step;
    rho > 3/4 with the step at the boundary: twice the radius (at most r_max);
    otherwise unchanged.
    """
    if not np.isfinite(rho) or rho < RHO_POOR:
        return SHRINK * min(radius, max(step_inf, 0.0)) if step_inf > 0 else SHRINK * radius
    if rho > RHO_GOOD and step_inf >= 0.9 * radius:
        return min(GROW * radius, r_max)
    return min(radius, r_max)
