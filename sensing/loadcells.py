"""Load cells: raw voltages -> forces -> ground-reaction force and CoP (Eq. 2).

Each cell is affine, ``f = a * S + b`` (S the raw voltage, a in N/V, b in N),
which is the model the self-calibration (MFSC) fits, so everything here takes
the calibration as an explicit ``(8, 2)`` array of ``[a, b]`` rows rather than
reading it from the rig: the nominal values, a fitted set and a deliberately
wrong set must all flow through the same code.

The CoP is Eq. 2 of the seed paper, ``C = sum f_i p_i / sum f_i``, over the
4 cells of one shoe or all 8 in double support.  It is literal: forces are not
clipped at zero, because a slightly negative, drifted cell is exactly what the
calibration must see.  When the summed load is too small the ratio is
meaningless (and would be NaN at zero), so :func:`cop` raises
:class:`~proprio.sensing.measurement.UndefinedCopError` with the reason instead of
returning NaN or a made-up zero.

Cell order is the rig's: 0-3 left shoe, 4-7 right shoe, each front-left,
front-right, rear-left, rear-right.
"""

from __future__ import annotations

import numpy as np

from proprio.contracts import CELLS_PER_SHOE, N_CELLS, SIDES, Side
from proprio.sensing.measurement import UndefinedCopError

__all__ = [
    "MIN_LOAD_N",
    "UNLOADED_FOOT_N",
    "average_raw",
    "cop",
    "cop_both_shoes",
    "cop_shoe",
    "forces_from_raw",
    "grf",
    "grf_per_side",
    "loaded_sides",
    "shoe_forces",
    "shoe_slice",
    "validate_calibration",
]

#: Below this total vertical load (N) the CoP of a set of cells is undefined.
#: 1 N is ~2 % of a NAO V6's weight (~54 N): far above cell noise on a
#: standing robot, far below any real support load.
MIN_LOAD_N = 1.0

#: A shoe carrying less than this (N) counts as unloaded (in the air, or only
#: brushing the floor).  Larger than :data:`MIN_LOAD_N` because it sums the
#: offsets and noise of 4 cells that carry nothing.
UNLOADED_FOOT_N = 2.0


def _as_float_array(x: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or infinite values: {a!r}")
    return a


def validate_calibration(calibration: np.ndarray) -> np.ndarray:
    """Return the calibration as a float ``(8, 2)`` array of ``[a, b]``, or raise ValueError.

    A flat ``(16,)`` vector ``(a1, b1, ..., a8, b8)`` (the MFSC parameter
    vector zeta) is accepted and reshaped.
    """
    cal = _as_float_array(calibration, "calibration")
    if cal.shape == (2 * N_CELLS,):
        cal = cal.reshape(N_CELLS, 2)
    if cal.shape != (N_CELLS, 2):
        raise ValueError(
            f"calibration must have shape ({N_CELLS}, 2) rows [a, b] "
            f"(or flat ({2 * N_CELLS},)), got {cal.shape}"
        )
    if np.any(cal[:, 0] == 0.0):
        raise ValueError(f"calibration gains a must be non-zero, got {cal[:, 0].tolist()}")
    return cal


def _raw(raw_v: np.ndarray) -> np.ndarray:
    raw = _as_float_array(raw_v, "raw_v")
    if raw.ndim not in (1, 2) or raw.shape[-1] != N_CELLS or raw.size == 0:
        raise ValueError(
            f"raw_v must have shape ({N_CELLS},) or (k, {N_CELLS}) with k >= 1, got {raw.shape}"
        )
    return raw


def average_raw(raw_v: np.ndarray) -> np.ndarray:
    """Mean ``(8,)`` reading of ``(k, 8)`` raw samples (a ``(8,)`` reading is returned as is).

    Averaging a few readings of a settled robot is the sensing noise filter.
    """
    raw = _raw(raw_v)
    return raw if raw.ndim == 1 else raw.mean(axis=0)


def forces_from_raw(raw_v: np.ndarray, calibration: np.ndarray) -> np.ndarray:
    """Cell forces (N) ``f = a * S + b`` for ``(8,)`` or ``(k, 8)`` raw voltages."""
    raw = _raw(raw_v)
    cal = validate_calibration(calibration)
    return raw * cal[:, 0] + cal[:, 1]


def _forces(forces: np.ndarray, n: int | None = None) -> np.ndarray:
    f = _as_float_array(forces, "forces")
    if f.ndim != 1 or f.size == 0 or (n is not None and f.shape != (n,)):
        want = f"({n},)" if n is not None else "(N,) with N >= 1"
        raise ValueError(f"forces must have shape {want}, got {f.shape}")
    return f


def grf(forces: np.ndarray) -> float | np.ndarray:
    """Total vertical ground-reaction force (N): the sum over the last axis.

    ``(N,)`` forces give a float; ``(k, N)`` give a ``(k,)`` array.
    """
    f = _as_float_array(forces, "forces")
    if f.ndim not in (1, 2) or f.shape[-1] == 0:
        raise ValueError(f"forces must have shape (N,) or (k, N), got {f.shape}")
    total = f.sum(axis=-1)
    return float(total) if f.ndim == 1 else total


def shoe_slice(side: Side) -> slice:
    """Indices of one shoe's cells in the rig cell order."""
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, got {side!r}")
    start = 0 if side == "left" else CELLS_PER_SHOE
    return slice(start, start + CELLS_PER_SHOE)


def shoe_forces(forces: np.ndarray, side: Side) -> np.ndarray:
    """The 4 forces of one shoe from the 8 cell forces."""
    return _forces(forces, N_CELLS)[shoe_slice(side)]


def grf_per_side(forces: np.ndarray) -> dict[Side, float]:
    """Vertical load (N) carried by each shoe."""
    f = _forces(forces, N_CELLS)
    return {side: float(f[shoe_slice(side)].sum()) for side in SIDES}


def loaded_sides(forces: np.ndarray, threshold_n: float = UNLOADED_FOOT_N) -> tuple[Side, ...]:
    """The shoes carrying at least ``threshold_n``: ("left", "right") in double support."""
    per_side = grf_per_side(forces)
    return tuple(side for side in SIDES if per_side[side] >= threshold_n)


def cop(
    forces: np.ndarray,
    positions: np.ndarray,
    min_load_n: float = MIN_LOAD_N,
    *,
    what: str = "cells",
) -> np.ndarray:
    """Centre of pressure ``[x, y]`` by Eq. 2: ``sum f_i p_i / sum f_i``.

    ``positions`` are the ``(N, 2)`` cell positions in whatever frame the CoP
    is wanted in.  Raises :class:`UndefinedCopError` when the total load is
    below ``min_load_n`` (``what`` names the cells in the message).
    """
    f = _forces(forces)
    p = _as_float_array(positions, "positions")
    if p.shape != (f.size, 2):
        raise ValueError(f"positions must have shape ({f.size}, 2) to match forces, got {p.shape}")
    if not min_load_n > 0.0:
        raise ValueError(f"min_load_n must be positive, got {min_load_n}")
    total = float(f.sum())
    if total < min_load_n:
        raise UndefinedCopError(
            f"CoP of {what} undefined: total load {total:.3f} N is below {min_load_n:g} N "
            f"(the {what} carry (almost) no weight)"
        )
    return (f @ p) / total


def cop_shoe(
    forces: np.ndarray,
    positions: np.ndarray,
    side: Side,
    min_load_n: float = UNLOADED_FOOT_N,
) -> np.ndarray:
    """CoP of one shoe (Eq. 2 over its 4 cells).

    ``forces`` are the 8 cell forces; ``positions`` are either that shoe's
    ``(4, 2)`` cell positions or all ``(8, 2)``.  An unloaded shoe (below
    ``min_load_n``, default :data:`UNLOADED_FOOT_N`) raises UndefinedCopError.
    """
    p = _as_float_array(positions, "positions")
    if p.shape == (N_CELLS, 2):
        p = p[shoe_slice(side)]
    elif p.shape != (CELLS_PER_SHOE, 2):
        raise ValueError(
            f"positions must have shape ({CELLS_PER_SHOE}, 2) or ({N_CELLS}, 2), got {p.shape}"
        )
    return cop(shoe_forces(forces, side), p, min_load_n, what=f"the {side} shoe")


def cop_both_shoes(
    forces: np.ndarray, positions: np.ndarray, min_load_n: float = MIN_LOAD_N
) -> np.ndarray:
    """CoP over all 8 cells (double support, or single support with the other shoe at ~0 N).

    ``positions`` must be ``(8, 2)`` in one common frame (e.g. the floating base).
    """
    f = _forces(forces, N_CELLS)
    return cop(f, positions, min_load_n, what="both shoes")
