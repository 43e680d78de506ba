"""Broyden rank-1 updates of a measured Jacobian (between probe refreshes).

Levenberg-Marquardt with ``jacobian_refresh: N`` measures the Jacobian J of
the weighted residual by central-difference probes (2n searches) once every
N updates.  In between, J is corrected from what every update measures
anyway, the step dq = q_{k+1} - q_k and the residual change
dr = r(q_{k+1}) - r(q_k), by Broyden's ("good") rank-1 update

    J+ = J + (dr - J dq) dq^T / (dq^T dq)

the smallest change of J (Frobenius norm) that reproduces the measured
secant dr = J+ dq.  Such an update costs one search: the base measurement.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MIN_SECANT_RAD", "broyden_update", "needs_jacobian"]

#: Steps shorter than this (rad, Euclidean) carry no secant information.
MIN_SECANT_RAD = 1e-6


def broyden_update(J: np.ndarray, dq: np.ndarray, dr: np.ndarray) -> np.ndarray:
    """J corrected so that J+ dq = dr (unchanged when |dq| < MIN_SECANT_RAD)."""
    J = np.asarray(J, dtype=float)
    dq = np.asarray(dq, dtype=float)
    dr = np.asarray(dr, dtype=float)
    if J.shape != (dr.size, dq.size):
        raise ValueError(f"J is {J.shape}, the secant pair is ({dr.size}, {dq.size})")
    nn = float(dq @ dq)
    if nn < MIN_SECANT_RAD**2:
        return J.copy()
    return J + np.outer(dr - J @ dq, dq) / nn


def needs_jacobian(*, has_jacobian: bool, age: int, refresh: int, cost_rose: bool) -> bool:
    """Whether this update measures J by probes rather than Broyden-updating it.

    ``age``: updates done since J was last measured (1 right after the
    update that measured it); ``refresh``: the task's ``jacobian_refresh``
    N, so J is measured every N updates; ``cost_rose``: the last update
    raised f.  When that last step came from a Broyden-updated J (age > 1)
    the secant model failed and J is measured afresh; a step from a freshly
    measured J that raised f only raises the damping.
    """
    if not has_jacobian or refresh <= 1:
        return True
    if age >= refresh:
        return True
    return bool(cost_rose and age > 1)
