"""SPSA: simultaneous-perturbation gradient estimates (Spall 1992).

Every searched joint is perturbed at once, by +c_k Delta and by -c_k Delta
with Delta a vector of random signs, so a gradient estimate costs two
searches whatever the number of joints:

    g_j = (f(q + d+) - f(q + d-)) / (d+_j - d-_j)

with d+ = c_k Delta and d- = -c_k Delta as commanded (a joint limit may
shorten a side; a joint whose two sides coincide gets g_j = 0).  The
estimate is unbiased to O(c_k^2) but noisy in direction; the gains decay as

    a_k = a / (k + 1 + A)^alpha,   c_k = c / (k + 1)^gamma

(Spall's practical exponents alpha = 0.602, gamma = 0.101).
"""

from __future__ import annotations

import numpy as np

__all__ = ["MIN_SPAN_RAD", "spsa_directions", "spsa_gains", "spsa_gradient"]

#: A joint whose two perturbations differ by less than this (rad) gets g_j = 0.
MIN_SPAN_RAD = 1e-9


def spsa_directions(seed: int, update: int, n: int) -> np.ndarray:
    """Delta in {-1, +1}^n for update ``update``, reproducible from ``seed``."""
    rng = np.random.default_rng([int(seed), int(update)])
    return rng.choice(np.array([-1.0, 1.0]), size=n)


def spsa_gains(
    k: int, *, a: float, c: float, stability: float, alpha: float, gamma: float
) -> tuple[float, float]:
    """(a_k, c_k) of update k (0-based)."""
    return float(a / (k + 1 + stability) ** alpha), float(c / (k + 1) ** gamma)


def spsa_gradient(
    f_plus: float, f_minus: float, d_plus: np.ndarray, d_minus: np.ndarray
) -> np.ndarray:
    """g_j = (f+ - f-) / (d+_j - d-_j), 0 where the span vanishes."""
    span = np.asarray(d_plus, dtype=float) - np.asarray(d_minus, dtype=float)
    g = np.zeros_like(span)
    ok = np.abs(span) >= MIN_SPAN_RAD
    g[ok] = (float(f_plus) - float(f_minus)) / span[ok]
    return g
