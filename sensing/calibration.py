"""Model-free self-calibration of the force-sensing shoes (MFSC, seed paper Sec. V).

Each load cell is affine, ``f = a * S + b`` (Eq. 11; S the raw voltage, a in
N/V, b in N).  Cells drift (repairs, re-tightened screws, temperature), and a
model-free robot has no model from which to predict what its shoes *should*
read.  MFSC replaces the model by the robot's own past:

- **Phase 1** (shoes accurate): the robot follows planned CoP paths with the
  model-free controller; the measured GRF ``n_r``, CoP ``c_r`` and per-cell
  forces ``f_r`` are stored with the joint trajectory.
- **Phase 2** (shoes drifted): the robot replays the stored trajectory; at
  every replayed posture we record the raw voltages ``S`` and the camera's cell
  positions ``p``.  The 16 parameters ``zeta = (a_1, b_1, ..., a_8, b_8)`` are
  fitted by nonlinear least squares (Eq. 12) starting from one shared
  ``(a_0, b_0)`` obtained by linear least squares (Eq. 13), and judged by the
  MAE of GRF (Eq. 14) and CoP (Eq. 15) on training and held-out samples.

Reading of the reference (the "unknown payload").  The paper says "the camera
only serves as an unknown mass, making the robot model uncertain": the mass is
what defeats a *model-based* calibration (no model knows the camera), not a
change between the phases.  This module therefore takes the reference to be
recorded **with the payload already mounted**, so that at each replayed
posture the true loads equal the reference loads and only the cells drifted.
That is the only reading under which the paper's 0.09 N GRF MAE against the
reference is a statement about accuracy.  If a payload is added *between* the
phases, the reference is wrong, and nothing in Eq. 12 can tell: when the
payload sits near the centre of mass the phase-2 forces are the reference
forces scaled by ``(W + P) / W``, which the gains absorb exactly, so the fit
"succeeds" with reference-level MAE while every gain is biased by ``W / (W + P)``
(the tests demonstrate this).  Dropping the GRF and per-cell terms does not
rescue it either: the CoP is invariant to scaling all ``(a_i, b_i)`` together,
so a CoP-only fit has no scale; :func:`fit` refuses ``w_n = w_f = 0``.  Record a
new reference after changing the payload.

Frames and units.  Positions are in metres in one horizontal frame shared by
all 8 cells (the world-tag frame, as the camera measures them each sample);
CoP residuals and MAEs are reported in millimetres, forces in newtons.

This module is pure numerics on recorded arrays: it never imports the
simulator and never uses a robot model (the model-free boundary).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy.optimize import least_squares

from proprio.contracts import CELL_NAMES, CELLS_PER_SHOE, N_CELLS, SIDES
from proprio.errors import ProprioError, UserError

__all__ = [
    "CALIBRATION_FORMAT",
    "DEFAULT_TEST_FRACTION",
    "DEFAULT_WEIGHTS",
    "MIN_CELL_FORCE_STD_N",
    "MIN_COP_STD_M",
    "MIN_RAW_STD_V",
    "MIN_REFERENCE_GRF_N",
    "MIN_SAMPLES",
    "MIN_SHOE_LOAD_FRACTION",
    "N_PARAMS",
    "REFERENCE_SUM_TOLERANCE",
    "CalibrationDataError",
    "CalibrationDataset",
    "CalibrationError",
    "CalibrationFileError",
    "CalibrationRejectedError",
    "CalibrationReport",
    "FitResult",
    "SplitMode",
    "calibrate",
    "commit_calibration",
    "evaluate",
    "fit",
    "initial_guess",
    "load_calibration",
    "predict",
    "save_calibration",
    "split_indices",
    "split_train_test",
]

# --------------------------------------------------------------------------- constants

#: Unknowns of Eq. 12: a gain and an offset for each of the 8 cells.
N_PARAMS = 2 * N_CELLS

#: Fewest samples a fit accepts.  Each sample gives 11 equations (GRF, 2 CoP,
#: 8 cells), so 10 samples are already 110 equations for 16 unknowns; the
#: floor is about having enough distinct *postures* for the noise to average.
MIN_SAMPLES = 10

#: A reference sample whose GRF is below this (N) has no defined CoP.  Same
#: value as the load-cell module's CoP threshold: ~2 % of a NAO's weight.
MIN_REFERENCE_GRF_N = 1.0

#: A shoe must carry at least this fraction of the GRF in some sample, or its
#: 4 cells never see load and their (a, b) cannot be identified.
MIN_SHOE_LOAD_FRACTION = 0.05

#: Below this standard deviation (N) of a cell's reference force over the
#: data set the cell's gain cannot be separated from its offset.
MIN_CELL_FORCE_STD_N = 0.1

#: Below this standard deviation (V) a cell's raw voltage is constant: a
#: microvolt is under any ADC's resolution, so the cell is stuck, saturated or
#: disconnected, and no data can separate its gain from its offset.
MIN_RAW_STD_V = 1e-6

#: The reference CoP must move by at least this (m, standard deviation) in x
#: or y; with one CoP the 8 cells' shares of the load are not observable.
MIN_COP_STD_M = 0.002

#: The reference per-cell forces and the reference GRF come from the same
#: (accurate) shoes, so their sum must match ``n_r``; a median relative
#: mismatch above this means mixed-up units, cell order or files.
REFERENCE_SUM_TOLERANCE = 0.10

#: Default ``(w_n, w_c, w_f)`` of Eq. 12, for residuals in N, mm and N.  One
#: newton of error in one cell at a ~8 cm lever under ~55 N moves the CoP by
#: ~1.5 mm, so "1 mm ~ 1 N" keeps all three terms on the same footing; with
#: equal weights the 8 per-cell rows dominate, which is right: they are the
#: only terms that separate the 8 offsets (the GRF and CoP only see three
#: combinations of them when the feet barely move).
DEFAULT_WEIGHTS: tuple[float, float, float] = (1.0, 1.0, 1.0)

#: Default held-out fraction for :func:`calibrate`.
DEFAULT_TEST_FRACTION = 0.3

#: ``format`` tag of a calibration file.
CALIBRATION_FORMAT = "proprio-calibration/1"

_M_TO_MM = 1000.0

SplitMode = Literal["block", "interleaved", "random"]

# --------------------------------------------------------------------------- errors


class CalibrationError(ProprioError, RuntimeError):
    """Base class of everything the self-calibration refuses to do."""


class CalibrationDataError(UserError, CalibrationError, ValueError):
    """The recorded data cannot support a calibration; the message says why."""


class CalibrationFileError(UserError, CalibrationError):
    """A calibration file cannot be read or written; the message names the path."""


class CalibrationRejectedError(CalibrationError):
    """A fit is not good enough to replace the stored calibration."""


# --------------------------------------------------------------------------- data


def _cell_label(i: int) -> str:
    return f"cell {i} ({SIDES[i // CELLS_PER_SHOE]} shoe, {CELL_NAMES[i % CELLS_PER_SHOE]})"


def _first_bad(a: np.ndarray) -> str:
    """Where the first non-finite entry of a (K, ...) array is, in words."""
    idx = [int(i) for i in np.argwhere(~np.isfinite(a))[0]]
    where = f"sample {idx[0]}"
    return where + (f", index {tuple(idx[1:])}" if len(idx) > 1 else "")


@dataclass(frozen=True)
class CalibrationDataset:
    """K phase-2 samples paired with their phase-1 reference (paper symbols in brackets).

    - ``raw_v``: (K, 8) raw cell voltages [S], V.
    - ``positions_m``: (K, 8, 2) cell positions [p] in one horizontal frame
      (the world-tag frame), m, as the camera measured them at each sample.
    - ``grf_ref_n``: (K,) reference ground-reaction force [n_r], N.
    - ``cop_ref_m``: (K, 2) reference CoP [c_r] in the same frame, m.
    - ``forces_ref_n``: (K, 8) reference per-cell forces [f_r], N.

    Construction validates shapes and finiteness always, and, unless
    ``check_fittable=False``, that the data can identify all 16 parameters
    (enough samples, load on both shoes, every cell's load and voltage
    varying, a moving CoP).  Evaluation-only sets (a held-out block of a
    smooth trajectory may well stand on one foot) pass ``check_fittable=False``.
    Arrays are copied and made read-only, so a validated set stays valid.
    """

    raw_v: np.ndarray
    positions_m: np.ndarray
    grf_ref_n: np.ndarray
    cop_ref_m: np.ndarray
    forces_ref_n: np.ndarray
    check_fittable: bool = field(default=True, compare=False)

    def __post_init__(self) -> None:
        specs = (
            ("raw_v", "raw voltages S", (N_CELLS,)),
            ("positions_m", "cell positions p", (N_CELLS, 2)),
            ("grf_ref_n", "reference GRF n_r", ()),
            ("cop_ref_m", "reference CoP c_r", (2,)),
            ("forces_ref_n", "reference cell forces f_r", (N_CELLS,)),
        )
        k: int | None = None
        for name, label, tail in specs:
            try:
                arr = np.array(getattr(self, name), dtype=float, copy=True)
            except (TypeError, ValueError) as exc:
                raise CalibrationDataError(
                    f"{label} ({name}) is not a numeric array: {exc}"
                ) from exc
            want = "(K" + "".join(f", {d}" for d in tail) + ")"
            if arr.ndim != 1 + len(tail) or arr.shape[1:] != tail:
                raise CalibrationDataError(
                    f"{label} ({name}) must have shape {want}, got {arr.shape}"
                )
            if k is None:
                k = arr.shape[0]
            elif arr.shape[0] != k:
                raise CalibrationDataError(
                    f"{label} ({name}) has {arr.shape[0]} samples but raw voltages S have {k}: "
                    "every array needs one row per sample"
                )
            if not np.all(np.isfinite(arr)):
                raise CalibrationDataError(
                    f"{label} ({name}) contains NaN or infinite values (first at {_first_bad(arr)})"
                )
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if k == 0:
            raise CalibrationDataError("the data set is empty: no samples were recorded")
        low = np.flatnonzero(self.grf_ref_n < MIN_REFERENCE_GRF_N)
        if low.size:
            raise CalibrationDataError(
                f"reference GRF n_r is below {MIN_REFERENCE_GRF_N} N in {low.size} sample(s) "
                f"(first: sample {low[0]}, {self.grf_ref_n[low[0]]:.3g} N): the CoP is undefined "
                "there; drop samples where the robot was not standing on the shoes"
            )
        mismatch = np.abs(self.forces_ref_n.sum(axis=1) - self.grf_ref_n) / self.grf_ref_n
        if float(np.median(mismatch)) > REFERENCE_SUM_TOLERANCE:
            raise CalibrationDataError(
                "reference cell forces f_r do not add up to the reference GRF n_r "
                f"(median mismatch {100 * float(np.median(mismatch)):.0f} %, tolerance "
                f"{100 * REFERENCE_SUM_TOLERANCE:.0f} %): both must come from the same accurate "
                "shoes; check units (N, not kg) and that the files belong together"
            )
        if self.check_fittable:
            self.validate_for_fit()

    @property
    def n_samples(self) -> int:
        return int(self.raw_v.shape[0])

    def validate_for_fit(self) -> None:
        """Raise :class:`CalibrationDataError` unless the data can identify all 16 parameters."""
        k = self.n_samples
        if k < MIN_SAMPLES or 11 * k <= N_PARAMS:
            raise CalibrationDataError(
                f"only {k} sample(s); a calibration needs at least {MIN_SAMPLES} "
                f"(it fits {N_PARAMS} unknowns, a gain and an offset for each of {N_CELLS} cells): "
                "record more postures"
            )
        for s, side in enumerate(SIDES):
            cells = slice(s * CELLS_PER_SHOE, (s + 1) * CELLS_PER_SHOE)
            share = self.forces_ref_n[:, cells].sum(axis=1) / self.grf_ref_n
            if float(share.max()) < MIN_SHOE_LOAD_FRACTION:
                raise CalibrationDataError(
                    f"the {side} shoe carries almost no load in every sample (at most "
                    f"{100 * float(share.max()):.1f} % of the GRF, need "
                    f"{100 * MIN_SHOE_LOAD_FRACTION:.0f} % somewhere): its {CELLS_PER_SHOE} cells "
                    "cannot be calibrated; replay postures that shift weight onto both feet"
                )
        cop_std = self.cop_ref_m.std(axis=0)
        if float(cop_std.max()) < MIN_COP_STD_M:
            raise CalibrationDataError(
                f"the reference CoP barely moves (std {1e3 * cop_std[0]:.2f} mm in x, "
                f"{1e3 * cop_std[1]:.2f} mm in y; need >= {1e3 * MIN_COP_STD_M:.0f} mm in one "
                "axis): with one CoP the cells' shares of the load cannot be told apart; replay "
                "a trajectory that sweeps the CoP across the support polygon"
            )
        for i in range(N_CELLS):
            raw_std = float(self.raw_v[:, i].std())
            if raw_std < MIN_RAW_STD_V:
                raise CalibrationDataError(
                    f"{_cell_label(i)}: raw voltage never changes (std {raw_std:.2g} V): the cell "
                    "looks stuck, saturated or disconnected, and its gain cannot be separated "
                    "from its offset"
                )
            f_std = float(self.forces_ref_n[:, i].std())
            if f_std < MIN_CELL_FORCE_STD_N:
                raise CalibrationDataError(
                    f"{_cell_label(i)}: reference force barely changes (std {f_std:.3g} N, need "
                    f">= {MIN_CELL_FORCE_STD_N} N): its gain cannot be separated from its offset; "
                    "replay a trajectory that loads and unloads every cell"
                )

    def subset(
        self, indices: np.ndarray | Sequence[int], *, check_fittable: bool
    ) -> CalibrationDataset:
        """The samples at ``indices`` (in that order) as a new data set."""
        idx = np.asarray(indices, dtype=int)
        return CalibrationDataset(
            raw_v=self.raw_v[idx],
            positions_m=self.positions_m[idx],
            grf_ref_n=self.grf_ref_n[idx],
            cop_ref_m=self.cop_ref_m[idx],
            forces_ref_n=self.forces_ref_n[idx],
            check_fittable=check_fittable,
        )


# --------------------------------------------------------------------------- split


def split_indices(
    n_samples: int,
    test_fraction: float = DEFAULT_TEST_FRACTION,
    seed: int = 0,
    mode: SplitMode = "block",
) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic ``(train, test)`` index arrays, each sorted.

    ``mode``:

    - ``"block"`` (default): the test set is one contiguous block of the
      trajectory (never wrapping round), its start drawn from ``seed``.  The
      paper holds out a separate portion of the trajectory; on a smooth replay
      neighbouring samples are nearly the same posture, so scattering test
      samples among training ones would test interpolation of the noise, not
      generalisation.
    - ``"interleaved"``: evenly spaced samples (deterministic, seed unused).
    - ``"random"``: a uniformly random subset drawn from ``seed``.

    The test set has ``round(test_fraction * n)`` samples, at least 1 and
    leaving at least 1 for training.
    """
    if not 0.0 < test_fraction < 1.0:
        raise ValueError(f"test_fraction must be in (0, 1), got {test_fraction}")
    if n_samples < 2:
        raise ValueError(f"need at least 2 samples to split, got {n_samples}")
    n_test = min(max(round(test_fraction * n_samples), 1), n_samples - 1)
    rng = np.random.default_rng(seed)
    if mode == "block":
        start = int(rng.integers(0, n_samples - n_test + 1))
        test = np.arange(start, start + n_test)
    elif mode == "interleaved":
        test = np.unique(np.round(np.linspace(0, n_samples - 1, n_test + 2)[1:-1]).astype(int))
    elif mode == "random":
        test = np.sort(rng.choice(n_samples, size=n_test, replace=False))
    else:
        raise ValueError(f"mode must be 'block', 'interleaved' or 'random', got {mode!r}")
    mask = np.zeros(n_samples, dtype=bool)
    mask[test] = True
    return np.flatnonzero(~mask), np.flatnonzero(mask)


def split_train_test(
    dataset: CalibrationDataset,
    test_fraction: float = DEFAULT_TEST_FRACTION,
    seed: int = 0,
    mode: SplitMode = "block",
) -> tuple[CalibrationDataset, CalibrationDataset]:
    """A fittable training set and an evaluation-only test set (see :func:`split_indices`).

    Raises :class:`CalibrationDataError` if the training part alone cannot
    identify the parameters (say the held-out block took every sample that
    loaded one foot); the message says it is the split's fault.
    """
    train_idx, test_idx = split_indices(dataset.n_samples, test_fraction, seed, mode)
    try:
        train = dataset.subset(train_idx, check_fittable=True)
    except CalibrationDataError as exc:
        raise CalibrationDataError(
            f"the training split ({train_idx.size} of {dataset.n_samples} samples, "
            f"mode={mode!r}, test_fraction={test_fraction}, seed={seed}) cannot be fitted: {exc}"
        ) from exc
    return train, dataset.subset(test_idx, check_fittable=False)


# --------------------------------------------------------------------------- model


def _as_params(params: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    p = np.asarray(params, dtype=float)
    if p.shape == (N_PARAMS,):
        p = p.reshape(N_CELLS, 2)
    if p.shape != (N_CELLS, 2):
        raise ValueError(
            f"params must have shape ({N_CELLS}, 2) rows [a, b] or ({N_PARAMS},), got {p.shape}"
        )
    if not np.all(np.isfinite(p)):
        raise ValueError(f"params contain NaN or infinite values: {p.tolist()}")
    return p


def _grf_cop(
    params: np.ndarray, ds: CalibrationDataset
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    f = ds.raw_v * params[:, 0] + params[:, 1]
    n = f.sum(axis=1)
    return f, n, np.einsum("ki,kid->kd", f, ds.positions_m)


def predict(
    params: np.ndarray | Sequence[Sequence[float]], dataset: CalibrationDataset
) -> tuple[np.ndarray, np.ndarray]:
    """GRF (K,) in N and CoP (K, 2) in m that ``params`` make of the raw voltages.

    Raises :class:`CalibrationError` where the predicted GRF is below
    :data:`MIN_REFERENCE_GRF_N` (CoP undefined) rather than return NaN.
    """
    p = _as_params(params)
    _, n, moment = _grf_cop(p, dataset)
    low = np.flatnonzero(n < MIN_REFERENCE_GRF_N)
    if low.size:
        raise CalibrationError(
            f"these parameters give a GRF below {MIN_REFERENCE_GRF_N} N in {low.size} sample(s) "
            f"(first: sample {low[0]}, {n[low[0]]:.3g} N): the CoP is undefined there"
        )
    return n, moment / n[:, None]


def evaluate(
    params: np.ndarray | Sequence[Sequence[float]], dataset: CalibrationDataset
) -> dict[str, float]:
    """MAE of GRF (Eq. 14, N) and CoP (Eq. 15, Euclidean, mm) against the reference."""
    n, c = predict(params, dataset)
    return {
        "grf_mae_n": float(np.mean(np.abs(n - dataset.grf_ref_n))),
        "cop_mae_mm": float(_M_TO_MM * np.mean(np.linalg.norm(c - dataset.cop_ref_m, axis=1))),
    }


def initial_guess(dataset: CalibrationDataset) -> tuple[float, float]:
    """One shared ``(a0, b0)`` for all cells by linear least squares (Eq. 13).

    Rows, per training sample k (all in newtons so one row weight fits all):

    - GRF: ``n_r[k] = a0 * sum_i S[k,i] + 8 * b0``;
    - moment, x and y: ``(c_r[k] - pbar_k) n_r[k] / L = (a0 * sum_i S[k,i] (p[k,i] - pbar_k)
      + b0 * sum_i (p[k,i] - pbar_k)) / L``.

    Eq. 13 as printed uses raw world-frame positions.  There the moment rows
    restate the GRF row times the distance to the world tag, so ``b0`` and the
    weighting hang on where the tag happens to lie.  Taking moments about
    each sample's cell centroid ``pbar_k`` makes the guess frame-invariant (the
    ``b0`` column then vanishes and ``b0`` comes from the GRF rows, the first
    row of the paper's guess before Eq. 13 rearranges it); dividing by the
    RMS cell lever ``L`` makes a 1 N error at a typical cell weigh the same in
    every row.
    """
    s = dataset.raw_v
    p = dataset.positions_m
    pbar = p.mean(axis=1, keepdims=True)
    rel = p - pbar
    lever = float(np.sqrt(np.mean(np.sum(rel**2, axis=2))))
    if lever <= 0.0:
        raise CalibrationDataError(
            "all cells sit at one point in every sample: positions p are wrong"
        )
    k = dataset.n_samples
    moment_ref = (dataset.cop_ref_m - pbar[:, 0, :]) * dataset.grf_ref_n[:, None] / lever
    rows = np.empty((3 * k, 2))
    rhs = np.empty(3 * k)
    rows[:k, 0], rows[:k, 1], rhs[:k] = s.sum(axis=1), float(N_CELLS), dataset.grf_ref_n
    for d in range(2):
        sl = slice((1 + d) * k, (2 + d) * k)
        rows[sl, 0] = np.einsum("ki,ki->k", s, rel[:, :, d]) / lever
        rows[sl, 1] = rel[:, :, d].sum(axis=1) / lever
        rhs[sl] = moment_ref[:, d]
    (a0, b0), *_ = np.linalg.lstsq(rows, rhs, rcond=None)
    if not (np.isfinite(a0) and np.isfinite(b0)) or a0 == 0.0:
        raise CalibrationDataError(
            f"the shared initial guess is degenerate (a0={a0}, b0={b0}): raw voltages do not "
            "follow the reference loads at all"
        )
    return float(a0), float(b0)


# --------------------------------------------------------------------------- fit


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit`.

    ``params`` (8, 2) rows ``[a, b]``; ``initial`` the Eq. 13 guess
    ``(a0, b0)``; ``cost`` is scipy's ``0.5 * sum(r**2)`` of the weighted
    residuals at the solution; ``success`` is False when the optimiser did
    not converge or produced a zero/non-finite gain.
    """

    params: np.ndarray
    initial: tuple[float, float]
    success: bool
    message: str
    cost: float
    nfev: int


def _check_weights(weights: Sequence[float]) -> tuple[float, float, float]:
    w = tuple(float(x) for x in weights)
    if len(w) != 3 or not all(math.isfinite(x) and x >= 0.0 for x in w):
        raise ValueError(
            f"weights must be three finite non-negative numbers (w_n, w_c, w_f), got {weights!r}"
        )
    if w[0] == 0.0 and w[2] == 0.0:
        raise ValueError(
            "w_n and w_f are both zero: the CoP alone does not change when every (a, b) is scaled "
            "together, so the fit would have no scale; give the GRF or the per-cell forces a weight"
        )
    return w  # type: ignore[return-value]


class _Problem:
    """Weighted residuals of Eq. 12 and their analytic Jacobian.

    Residual blocks, per sample: ``sqrt(w_n) (n - n_r)`` [N], ``sqrt(w_c) (c - c_r)``
    [mm, x then y], ``sqrt(w_f) (f - f_r)`` [N, 8 cells].  With ``f_i = a_i S_i + b_i``:
    ``dn/da_i = S_i``, ``dn/db_i = 1``, ``dc/da_i = S_i (p_i - c) / n``,
    ``dc/db_i = (p_i - c) / n``; the per-cell block is diagonal.
    """

    def __init__(self, ds: CalibrationDataset, weights: tuple[float, float, float]):
        self.ds = ds
        self.sw = tuple(math.sqrt(w) for w in weights)
        self.k = ds.n_samples

    def _state(self, zeta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        f, n, moment = _grf_cop(zeta.reshape(N_CELLS, 2), self.ds)
        # Keep the CoP finite while the optimiser explores: the data set
        # guarantees n_r >= MIN_REFERENCE_GRF_N, so a solution never lives here.
        n_safe = np.where(np.abs(n) < MIN_REFERENCE_GRF_N, np.copysign(MIN_REFERENCE_GRF_N, n), n)
        return f, n, moment / n_safe[:, None], n_safe

    def residuals(self, zeta: np.ndarray) -> np.ndarray:
        f, n, c, _ = self._state(zeta)
        ds, (sn, sc, sf) = self.ds, self.sw
        return np.concatenate(
            [
                sn * (n - ds.grf_ref_n),
                sc * _M_TO_MM * (c - ds.cop_ref_m).T.ravel(),
                sf * (f - ds.forces_ref_n).ravel(),
            ]
        )

    def jacobian(self, zeta: np.ndarray) -> np.ndarray:
        _, _, c, n_safe = self._state(zeta)
        ds, (sn, sc, sf), k = self.ds, self.sw, self.k
        s = ds.raw_v
        jac = np.zeros((11 * k, N_PARAMS))
        jac[:k, 0::2] = sn * s
        jac[:k, 1::2] = sn
        for d in range(2):
            lever = (ds.positions_m[:, :, d] - c[:, d : d + 1]) / n_safe[:, None]
            rows = slice((1 + d) * k, (2 + d) * k)
            jac[rows, 0::2] = sc * _M_TO_MM * s * lever
            jac[rows, 1::2] = sc * _M_TO_MM * lever
        cell_rows = 3 * k + np.arange(k * N_CELLS)
        cells = np.tile(np.arange(N_CELLS), k)
        jac[cell_rows, 2 * cells] = sf * s.ravel()
        jac[cell_rows, 2 * cells + 1] = sf
        return jac


def fit(
    dataset: CalibrationDataset,
    weights: Sequence[float] = DEFAULT_WEIGHTS,
    x0: np.ndarray | Sequence[Sequence[float]] | None = None,
    *,
    max_nfev: int | None = None,
) -> FitResult:
    """Fit all 16 ``(a_i, b_i)`` by nonlinear least squares on Eq. 12.

    Starts from ``x0`` ((8, 2) or (16,)) or, by default, the Eq. 13 guess for
    every cell.  Uses ``scipy.optimize.least_squares`` (trust-region
    reflective, analytic Jacobian, ``x_scale='jac'`` because gains (~10 N/V)
    and offsets (~1 N) live on different scales).  The GRF and per-cell
    residuals are linear in the parameters, only the CoP is not, so it
    converges in a handful of evaluations from the shared guess.
    """
    w = _check_weights(weights)
    if not dataset.check_fittable:
        dataset.validate_for_fit()
    a0, b0 = initial_guess(dataset)
    start = np.tile([a0, b0], N_CELLS) if x0 is None else _as_params(x0).ravel()
    problem = _Problem(dataset, w)
    sol = least_squares(
        problem.residuals,
        start,
        jac=problem.jacobian,
        method="trf",
        x_scale="jac",
        ftol=1e-12,
        xtol=1e-12,
        gtol=1e-12,
        max_nfev=max_nfev,
    )
    params = sol.x.reshape(N_CELLS, 2).copy()
    success, message = bool(sol.success), str(sol.message)
    if not np.all(np.isfinite(params)) or np.any(params[:, 0] == 0.0):
        success, message = False, f"fit produced a zero or non-finite gain ({message})"
    params.setflags(write=False)
    return FitResult(
        params=params,
        initial=(a0, b0),
        success=success,
        message=message,
        cost=float(sol.cost),
        nfev=int(sol.nfev),
    )


# --------------------------------------------------------------------------- calibrate


@dataclass(frozen=True)
class CalibrationReport:
    """Split, initial guess, fit and Eq. 14/15 errors of one self-calibration.

    ``train`` and ``test`` map ``"initial"`` / ``"calibrated"`` to
    :func:`evaluate` dicts, so the report shows what the fit bought on data it
    never saw.
    """

    train: dict[str, dict[str, float]]
    test: dict[str, dict[str, float]]
    params: np.ndarray
    initial_guess: tuple[float, float]
    n_train: int
    n_test: int
    weights: tuple[float, float, float]
    fit: FitResult

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (``calibration.json``); :func:`load_calibration` reads it."""
        return {
            "train": {k: dict(v) for k, v in self.train.items()},
            "test": {k: dict(v) for k, v in self.test.items()},
            "params": [[float(a), float(b)] for a, b in self.params],
            "initial_guess": [float(self.initial_guess[0]), float(self.initial_guess[1])],
            "n_train": int(self.n_train),
            "n_test": int(self.n_test),
            "weights": [float(x) for x in self.weights],
            "fit": {
                "success": bool(self.fit.success),
                "message": str(self.fit.message),
                "nfev": int(self.fit.nfev),
                "cost": float(self.fit.cost),
            },
        }


def calibrate(
    dataset: CalibrationDataset,
    weights: Sequence[float] = DEFAULT_WEIGHTS,
    test_fraction: float = DEFAULT_TEST_FRACTION,
    seed: int = 0,
    *,
    mode: SplitMode = "block",
) -> CalibrationReport:
    """Hold out a test block, fit on the rest, and score initial and fitted parameters on both."""
    w = _check_weights(weights)
    train, test = split_train_test(dataset, test_fraction, seed, mode)
    result = fit(train, w)
    initial = np.tile(result.initial, (N_CELLS, 1))

    def _scores(ds: CalibrationDataset) -> dict[str, dict[str, float]]:
        return {"initial": evaluate(initial, ds), "calibrated": evaluate(result.params, ds)}

    return CalibrationReport(
        train=_scores(train),
        test=_scores(test),
        params=result.params,
        initial_guess=result.initial,
        n_train=train.n_samples,
        n_test=test.n_samples,
        weights=w,
        fit=result,
    )


# --------------------------------------------------------------------------- files


def _json_default(obj: object) -> object:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _params_problem(params: np.ndarray) -> str | None:
    if params.shape != (N_CELLS, 2):
        return f"params must be {N_CELLS} rows [a, b], got shape {params.shape}"
    if not np.all(np.isfinite(params)):
        return f"params contain NaN or infinite values: {params.tolist()}"
    zero = np.flatnonzero(params[:, 0] == 0.0)
    if zero.size:
        return f"gain a is zero for {', '.join(_cell_label(int(i)) for i in zero)}"
    return None


def save_calibration(
    path: str | Path,
    params: np.ndarray | Sequence[Sequence[float]],
    *,
    meta: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``{"format", "params", "meta"}`` to ``path`` atomically.

    The text is built (and validated) first, written to a temporary file in
    the same directory, fsync'ed and moved over ``path`` with ``os.replace``,
    so a crash leaves either the old file or the new one, never half of one.
    """
    path = Path(path)
    try:
        arr = np.asarray(params, dtype=float)
    except (TypeError, ValueError) as exc:
        raise CalibrationFileError(
            f"{path}: refusing to write: params are not numeric ({exc})"
        ) from exc
    problem = _params_problem(arr)
    if problem:
        raise CalibrationFileError(f"{path}: refusing to write: {problem}")
    doc = {
        "format": CALIBRATION_FORMAT,
        "params": [[float(a), float(b)] for a, b in arr],
        "meta": dict(meta or {}),
    }
    try:
        text = json.dumps(doc, indent=2, allow_nan=False, default=_json_default) + "\n"
    except (TypeError, ValueError) as exc:
        raise CalibrationFileError(
            f"{path}: refusing to write: meta is not plain JSON ({exc})"
        ) from exc
    directory = path.parent
    if not directory.is_dir():
        raise CalibrationFileError(f"{path}: directory {directory} does not exist")
    try:
        mode = path.stat().st_mode & 0o777 if path.exists() else 0o644
        fd, tmp_name = tempfile.mkstemp(dir=directory, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise CalibrationFileError(f"{path}: cannot write ({exc.strerror})") from exc
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError):
            raise CalibrationFileError(f"{path}: cannot write ({exc.strerror or exc})") from exc
        raise
    # Persist the rename itself (POSIX); not possible everywhere, harmless to skip.
    with contextlib.suppress(OSError):
        dir_fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    return path


def _is_number(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def load_calibration(path: str | Path) -> np.ndarray:
    """Read a calibration file (or a :meth:`CalibrationReport.to_dict` file) as (8, 2) ``[a, b]``.

    Refuses, with :class:`CalibrationFileError` naming the path and the
    problem: unreadable files, malformed JSON, an unknown ``format``, missing
    keys, non-numeric entries, a wrong shape, NaN/infinite values, zero gains,
    and reports of failed fits.  A bad calibration is worse than none: it
    would silently steer the controller's CoP.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise CalibrationFileError(
            f"{path}: cannot read calibration ({exc.strerror or exc})"
        ) from exc
    except UnicodeDecodeError as exc:
        raise CalibrationFileError(f"{path}: not a text file ({exc})") from exc
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CalibrationFileError(
            f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
        ) from exc
    if not isinstance(doc, dict):
        raise CalibrationFileError(f"{path}: expected a JSON object, got {type(doc).__name__}")
    if "format" in doc:
        if doc["format"] != CALIBRATION_FORMAT:
            raise CalibrationFileError(
                f"{path}: unknown format {doc['format']!r} "
                f"(this version reads {CALIBRATION_FORMAT!r})"
            )
    elif "fit" in doc:
        fit_info = doc["fit"]
        if not isinstance(fit_info, dict) or "success" not in fit_info:
            raise CalibrationFileError(f"{path}: calibrate report has no 'fit.success' entry")
        if fit_info["success"] is not True:
            raise CalibrationFileError(
                f"{path}: this calibrate report records a failed fit "
                f"({fit_info.get('message', 'no message')}); its params are not a calibration"
            )
    else:
        raise CalibrationFileError(
            f"{path}: neither a calibration file (no 'format' key) nor a calibrate report "
            "(no 'fit' key)"
        )
    if "params" not in doc:
        raise CalibrationFileError(f"{path}: missing key 'params'")
    raw = doc["params"]
    if not (
        isinstance(raw, list)
        and all(isinstance(row, list) and all(_is_number(x) for x in row) for row in raw)
    ):
        raise CalibrationFileError(
            f"{path}: 'params' must be a list of [a, b] number pairs, got {json.dumps(raw)[:200]}"
        )
    if len({len(row) for row in raw}) > 1:
        raise CalibrationFileError(f"{path}: 'params' rows have different lengths")
    params = np.array(raw, dtype=float).reshape(len(raw), -1) if raw else np.zeros((0, 2))
    problem = _params_problem(params)
    if problem:
        raise CalibrationFileError(f"{path}: {problem}")
    return params


def commit_calibration(
    path: str | Path, report: CalibrationReport, *, meta: Mapping[str, Any] | None = None
) -> Path:
    """Save ``report.params`` to ``path`` only if the fit earned it.

    Refuses with :class:`CalibrationRejectedError`, leaving any existing file
    untouched, when the optimiser did not succeed or when the calibrated
    parameters do worse than the shared initial guess in GRF or CoP MAE, on
    the held-out test set or on the training set.  A fit that cannot beat one
    shared ``(a0, b0)`` on data it never saw has learnt noise or bad data.  One
    that is worse on its own training data in one MAE has traded it for the
    other, which consistent data never ask for: in a composed walk +
    calibration run (seed 1) the replay met other contacts than the
    reference, and the fit raised the training GRF MAE from 0.24 to 0.64 N
    to lower the CoP's.  ``meta`` is merged with the report summary into the
    file's ``meta``.
    """
    path = Path(path)
    if not report.fit.success:
        raise CalibrationRejectedError(
            f"{path} left unchanged: the fit did not succeed ({report.fit.message})"
        )
    for split, where in (("test", "on the held-out test set"), ("train", "on its training set")):
        maes = getattr(report, split)
        initial, calibrated = maes["initial"], maes["calibrated"]
        worse = [
            f"{key} {calibrated[key]:.4g} > {initial[key]:.4g}"
            for key in ("grf_mae_n", "cop_mae_mm")
            if not calibrated[key] <= initial[key]
        ]
        if worse:
            raise CalibrationRejectedError(
                f"{path} left unchanged: {where} the calibration is worse than the "
                f"initial guess ({'; '.join(worse)})"
            )
    summary = report.to_dict()
    full_meta = {**dict(meta or {}), "report": {k: v for k, v in summary.items() if k != "params"}}
    return save_calibration(path, report.params, meta=full_meta)
