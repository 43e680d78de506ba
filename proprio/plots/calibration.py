"""Figures of a shoe self-calibration, after the seed paper's Fig. 5.

``plot(run_dir)`` reads ``calibration.json`` (the fitted parameters, the
shared initial guess and the report) and ``calibration_data.json`` (the
reference and replay samples and the train/test split), both written by
:mod:`proprio.behaviours.calibration`, and writes three PNGs into the run directory:

- ``calibration_grf.png`` (Fig. 5b): GRF over the samples -- the reference
  (accurate shoes), the drifted cells read with the shared initial guess
  (Eq. 13) and with the fitted parameters (Eq. 12) -- with the held-out test
  samples on a grey background; below it the absolute GRF errors on a log
  axis, so the sub-0.1 N level of a good fit stays visible;
- ``calibration_cop.png`` (Fig. 5c): the same for the CoP, x and y;
- ``calibration_cop_path.png`` (Fig. 5a): top view of the shoe outlines (at
  the poses vision measured, first and last sample) with the CoP path:
  reference circles, initial guess squares, calibrated triangles (training
  and test); in the right shoe's floating base, the frame of the fit
  (:data:`proprio.behaviours.calibration.FIT_FRAME_SIDE`).

Everything is recomputed from the recorded raw voltages and cell positions
with :func:`proprio.sensing.calibration.predict`, so the curves are exactly what the
report's MAEs summarise.  A run whose fit was refused has no
``calibration.json``; its ``calibration_rejected.json`` (same layout) is drawn
instead when asked for explicitly with :func:`plot_files`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes

from proprio.behaviours.calibration import (
    CALIBRATION_FILE,
    DATA_FILE,
    CalibrationRecord,
    dataset_from_record,
    load_data_file,
)
from proprio.contracts import CELLS_PER_SHOE, SIDES, RigLayout
from proprio.plots.style import SIDE_COLORS, new_figure, save_figure, styled
from proprio.sensing.calibration import CalibrationDataset, predict
from proprio.sensing.rig import default_rig

__all__ = [
    "COP_FILE",
    "GRF_FILE",
    "PATH_FILE",
    "CalibrationRun",
    "load_calibration_run",
    "plot",
    "plot_files",
]

GRF_FILE = "calibration_grf.png"
COP_FILE = "calibration_cop.png"
PATH_FILE = "calibration_cop_path.png"

#: Fig. 5's colours: reference blue, initial guess red, calibrated yellow
#: (train) and black (test) triangles in the top view.
REFERENCE_COLOR = "#1f5fbf"
INITIAL_COLOR = "#d62728"
CALIBRATED_COLOR = "#e6a700"
TEST_MARKER_COLOR = "#111111"
TEST_BACKGROUND = "#d9d9d9"
#: Background of the samples the fit left out (a shoe moved between the phases).
EXCLUDED_BACKGROUND = "#f4c7c3"
MM_PER_M = 1000.0
#: Floor of the log error axes (N, mm): an exact match plots here, not at -inf.
_ERROR_FLOOR = 1e-4


@dataclass(frozen=True)
class CalibrationRun:
    """What the figures need, recomputed from the files of one run."""

    run_dir: Path
    report: dict[str, Any]
    dataset: CalibrationDataset
    test: np.ndarray  # (K,) bool
    excluded: np.ndarray  # (K,) bool: left out of the fit (a shoe moved)
    grf: dict[str, np.ndarray]  # "reference" | "initial" | "calibrated" -> (K,)
    cop: dict[str, np.ndarray]  # same -> (K, 2), m
    record: CalibrationRecord


def _split_mask(record: CalibrationRecord, part: str, k: int) -> np.ndarray:
    """(k,) bool: the samples the fit's split lists under ``part`` ("test", "excluded")."""
    mask = np.zeros(k, dtype=bool)
    split = record.split or {}
    chosen = [i for i in split.get(part, []) if 0 <= int(i) < k]
    if chosen:
        mask[np.asarray(chosen, dtype=int)] = True
    return mask


def load_calibration_run(run_dir: Path, report_file: str = CALIBRATION_FILE) -> CalibrationRun:
    """Read a run's report and samples and predict GRF and CoP with both parameter sets."""
    run_dir = Path(run_dir)
    report = json.loads((run_dir / report_file).read_text(encoding="utf-8"))
    record = load_data_file(run_dir / DATA_FILE)
    ds = dataset_from_record(record, check_fittable=False)
    params = np.asarray(report["params"], dtype=float)
    a0, b0 = (float(x) for x in report["initial_guess"])
    initial = np.tile([a0, b0], (params.shape[0], 1))
    grf: dict[str, np.ndarray] = {"reference": np.asarray(ds.grf_ref_n)}
    cop: dict[str, np.ndarray] = {"reference": np.asarray(ds.cop_ref_m)}
    for name, p in (("initial", initial), ("calibrated", params)):
        grf[name], cop[name] = predict(p, ds)
    return CalibrationRun(
        run_dir=run_dir,
        report=report,
        dataset=ds,
        test=_split_mask(record, "test", ds.n_samples),
        excluded=_split_mask(record, "excluded", ds.n_samples),
        grf=grf,
        cop=cop,
        record=record,
    )


def _shade(ax: Axes, mask: np.ndarray, color: str, label: str) -> None:
    """A background behind the marked samples (contiguous runs of them)."""
    k = 0
    while k < mask.size:
        if mask[k]:
            j = k
            while j + 1 < mask.size and mask[j + 1]:
                j += 1
            ax.axvspan(
                k - 0.5,
                j + 0.5,
                color=color,
                alpha=0.7,
                linewidth=0,
                zorder=0,
                label=label if k == int(np.argmax(mask)) else None,
            )
            k = j + 1
        else:
            k += 1


def _shade_test(ax: Axes, run: CalibrationRun) -> None:
    """Grey behind the held-out samples, pink behind the ones the fit left out."""
    _shade(ax, run.test, TEST_BACKGROUND, "test samples")
    _shade(ax, run.excluded, EXCLUDED_BACKGROUND, "left out (a shoe moved)")


def _mae(report: dict[str, Any], split: str, which: str, key: str) -> float | None:
    try:
        return float(report[split][which][key])
    except (KeyError, TypeError, ValueError):
        return None


def _mae_label(report: dict[str, Any], which: str, key: str, unit: str) -> str:
    tr, te = _mae(report, "train", which, key), _mae(report, "test", which, key)
    if tr is None or te is None:
        return ""
    return f" (MAE train {tr:.3g} / test {te:.3g} {unit})"


def _series(
    ax: Axes,
    x: np.ndarray,
    run: CalibrationRun,
    values: dict[str, np.ndarray],
    key: str,
    unit: str,
    scale: float = 1.0,
) -> None:
    ax.plot(
        x,
        scale * values["reference"],
        color=REFERENCE_COLOR,
        linewidth=2.2,
        label="reference (accurate shoes)",
        zorder=2,
    )
    ax.plot(
        x,
        scale * values["initial"],
        color=INITIAL_COLOR,
        marker="s",
        markersize=2.5,
        linewidth=1.0,
        label="initial guess" + _mae_label(run.report, "initial", key, unit),
        zorder=3,
    )
    ax.plot(
        x,
        scale * values["calibrated"],
        color=CALIBRATED_COLOR,
        marker="^",
        markersize=3,
        linewidth=1.0,
        label="calibrated" + _mae_label(run.report, "calibrated", key, unit),
        zorder=4,
    )


def _errors(ax: Axes, x: np.ndarray, err: dict[str, np.ndarray], unit: str) -> None:
    for name, color, marker in (
        ("initial", INITIAL_COLOR, "s"),
        ("calibrated", CALIBRATED_COLOR, "^"),
    ):
        ax.semilogy(
            x,
            np.maximum(err[name], _ERROR_FLOOR),
            color=color,
            marker=marker,
            markersize=2.5,
            linewidth=0.8,
            label=name,
        )
    ax.set_ylabel(f"|error| [{unit}]")


def _title(run: CalibrationRun, what: str) -> str:
    n_train, n_test = run.report.get("n_train"), run.report.get("n_test")
    return f"{what}: {run.dataset.n_samples} samples ({n_train} train, {n_test} test)"


def plot_grf(run: CalibrationRun, path: Path) -> Path:
    """Fig. 5b: GRF over the samples, and its errors."""
    x = np.arange(run.dataset.n_samples)
    with styled():
        fig = new_figure((8.0, 5.2))
        top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
        for ax in (top, bottom):
            _shade_test(ax, run)
        _series(top, x, run, run.grf, "grf_mae_n", "N")
        top.set_ylabel("GRF [N]")
        top.set_title(_title(run, "Ground-reaction force"))
        top.legend(loc="best")
        ref = run.grf["reference"]
        _errors(bottom, x, {k: np.abs(run.grf[k] - ref) for k in ("initial", "calibrated")}, "N")
        bottom.set_xlabel("sample (replayed posture)")
        return save_figure(fig, path)


def plot_cop(run: CalibrationRun, path: Path) -> Path:
    """Fig. 5c: CoP x and y over the samples, and the CoP error."""
    x = np.arange(run.dataset.n_samples)
    with styled():
        fig = new_figure((8.0, 7.0))
        ax_x, ax_y, ax_e = fig.subplots(3, 1, sharex=True, height_ratios=(2, 2, 1.6))
        for ax in (ax_x, ax_y, ax_e):
            _shade_test(ax, run)
        for ax, d, name in ((ax_x, 0, "x"), (ax_y, 1, "y")):
            _series(
                ax, x, run, {k: v[:, d] for k, v in run.cop.items()}, "cop_mae_mm", "mm", MM_PER_M
            )
            ax.set_ylabel(f"CoP {name} [mm]")
        ax_x.set_title(_title(run, "Centre of pressure"))
        ax_x.legend(loc="best")
        ref = run.cop["reference"]
        _errors(
            ax_e,
            x,
            {
                k: MM_PER_M * np.linalg.norm(run.cop[k] - ref, axis=1)
                for k in ("initial", "calibrated")
            },
            "mm",
        )
        ax_e.set_xlabel("sample (replayed posture)")
        return save_figure(fig, path)


def _shoe_pose_2d(rig: RigLayout, side: str, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R 2x2, t) mapping the shoe's cell layout onto the measured cell positions."""
    local = rig.shoe(side).cell_positions()[:, :2]  # type: ignore[arg-type]
    lc, mc = local.mean(axis=0), cells.mean(axis=0)
    u, _, vt = np.linalg.svd((local - lc).T @ (cells - mc))
    rot = (u @ vt).T
    if np.linalg.det(rot) < 0:  # a reflection: keep it a rotation
        vt[-1] *= -1
        rot = (u @ vt).T
    return rot, mc - rot @ lc


def plot_path(run: CalibrationRun, path: Path, rig: RigLayout | None = None) -> Path:
    """Fig. 5a: shoe outlines and the CoP paths over them (top view, mm)."""
    rig = rig or default_rig()
    pos = np.asarray(run.dataset.positions_m)
    with styled():
        fig = new_figure((7.0, 6.4))
        ax = fig.add_subplot()
        for s, side in enumerate(SIDES):
            for k, style in ((0, ":"), (pos.shape[0] - 1, "-")):
                cells = pos[k, s * CELLS_PER_SHOE : (s + 1) * CELLS_PER_SHOE]
                rot, t = _shoe_pose_2d(rig, side, cells)
                outline = np.asarray(rig.shoe(side).outline_m, dtype=float)[:, :2]
                xy = MM_PER_M * (outline @ rot.T + t)
                xy = np.vstack([xy, xy[:1]])
                ax.plot(xy[:, 0], xy[:, 1], color="black", linestyle=style, linewidth=1.0)
                if style == "-":
                    ax.fill(xy[:, 0], xy[:, 1], color=SIDE_COLORS[side], alpha=0.08, linewidth=0)
            ax.plot(
                *(MM_PER_M * pos[-1, s * CELLS_PER_SHOE : (s + 1) * CELLS_PER_SHOE].T),
                linestyle="none",
                marker=".",
                color=SIDE_COLORS[side],
                label=f"{side} shoe cells",
            )
        ref = MM_PER_M * run.cop["reference"]
        ax.plot(ref[:, 0], ref[:, 1], color="black", linewidth=0.8, zorder=2)
        ax.plot(
            ref[:, 0],
            ref[:, 1],
            linestyle="none",
            marker="o",
            markersize=6,
            markerfacecolor="none",
            markeredgecolor=REFERENCE_COLOR,
            label="reference",
            zorder=3,
        )
        ini = MM_PER_M * run.cop["initial"]
        ax.plot(
            ini[:, 0],
            ini[:, 1],
            linestyle="none",
            marker="s",
            markersize=4,
            markerfacecolor="none",
            markeredgecolor=INITIAL_COLOR,
            label="initial guess",
            zorder=3,
        )
        cal = MM_PER_M * run.cop["calibrated"]
        train = ~run.test & ~run.excluded
        for mask, color, label in (
            (train, CALIBRATED_COLOR, "calibrated (train)"),
            (run.test, TEST_MARKER_COLOR, "calibrated (test)"),
            (run.excluded, EXCLUDED_BACKGROUND, "left out"),
        ):
            if mask.any():
                ax.plot(
                    cal[mask, 0],
                    cal[mask, 1],
                    linestyle="none",
                    marker="^",
                    markersize=4,
                    color=color,
                    label=label,
                    zorder=4,
                )
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x, right shoe's floating base [mm] (forward)")
        ax.set_ylabel("y, right shoe's floating base [mm] (left)")
        ax.set_title("CoP path over the shoes (dotted: first sample, solid: last)")
        ax.legend(loc="best")
        return save_figure(fig, path)


def plot_files(run_dir: Path, report_file: str = CALIBRATION_FILE) -> list[Path]:
    """The three figures of ``run_dir`` from ``report_file`` (see the module docstring)."""
    run_dir = Path(run_dir)
    run = load_calibration_run(run_dir, report_file)
    stem = "" if report_file == CALIBRATION_FILE else Path(report_file).stem + "_"
    return [
        plot_grf(run, run_dir / (stem + GRF_FILE)),
        plot_cop(run, run_dir / (stem + COP_FILE)),
        plot_path(run, run_dir / (stem + PATH_FILE)),
    ]


def plot(run_dir: Path) -> list[Path]:
    """``proprio plot`` entry point: the figures of ``run_dir/calibration.json``.

    Returns [] when the run has no calibration data file (nothing to draw).
    """
    run_dir = Path(run_dir)
    if not (run_dir / DATA_FILE).exists():
        return []
    return plot_files(run_dir)
