"""Shoe self-calibration (MFSC) against load-cell noise: how close to the floor?

One simulator run (``proprio run``'s code on the task without its fit step,
so it records what ``proprio run calibrate_shoes`` records) takes the
calibration task's reference and replay with noise-free load cells and
undrifted shoes (``loadcell_noise_n=0``, ``loadcell_drift=0``), so the
recorded forces are the true mean cell loads of every posture in both
phases (the replay's physics included: whatever the feet did differently
the second time is in the data).  Then, for each noise level and seed, the
two phases are read the way the simulator reads them:

- drift: ``a = a_nom (1 + d u)``, ``b = b_nom + d v DRIFT_REFERENCE_LOAD_N``
  with ``u, v ~ U(-1, 1)`` from ``default_rng([seed, DRIFT_STREAM])`` (the sim's
  documented draw, :mod:`proprio.drivers.sim.options`);
- noise: each cell reading has Gaussian noise of std ``sigma``; a posture
  averages ``n`` readings (``samples_per_posture``), so its mean carries
  ``sigma / sqrt(n)``, drawn independently for the reference and the replay;
- reference: forces with the accurate (nominal) cells, GRF and CoP by Eq. 2
  with the reference positions; replay: raw volts ``(f + noise - b) / a``.

Each is fitted exactly as the Fit leaf does (:func:`proprio.sensing.calibration.calibrate`
with the task's fit weights and test fraction, block split).  The noise
floor is the MAE the *true* drifted parameters score on the same noisy data:
noise on the reference and the replay, plus whatever the replay did not
reproduce (the sigma = 0 row shows that part alone).  ``ratio = calibrated /
floor`` says how much the fit leaves on the table; below 1 the fit has
absorbed some of the replay's differences on the samples it saw.
The initial guess (Eq. 13) is reported beside them.

    python benchmarks/calibration.py --json [--seeds 5] [--noise 0 0.02 0.05 0.1 0.2]
        [--data DIR/calibration_data.json]   # reuse a noise-free recording

The recording is one run of the sweep runner (``--address`` runs it on a
cluster).  ``--data`` skips the simulator (about 3-4 minutes on 2 cores); the file must
come from a run with ``loadcell_noise_n=0 loadcell_drift=0`` (``--keep DIR``
keeps the one this script records).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from _common import add_sweep_args, bench_main, stats, sweep_runs

from proprio.behaviours.calibration import (
    DATA_FILE,
    CalibrationRecord,
    load_data_file,
    usable_samples,
)
from proprio.drivers.sim.options import DRIFT_REFERENCE_LOAD_N, DRIFT_STREAM
from proprio.sensing.calibration import (
    DEFAULT_TEST_FRACTION,
    CalibrationDataset,
    calibrate,
    evaluate,
    split_train_test,
)
from proprio.sensing.rig import default_rig

TASK = "calibrate_shoes"
#: The task's defaults: the sim's drift and noise (see tasks/calibrate_shoes.yaml).
DEFAULT_DRIFT = 0.15
DEFAULT_NOISE_LEVELS = (0.0, 0.01, 0.02, 0.05, 0.1, 0.2)
SIM_DEFAULT_NOISE_N = 0.05


def recording_task() -> Any:
    """The calibration task without its fit step (the fit happens here, per noise level)."""
    from proprio.sweep import TaskBundle
    from proprio.tasks.registry import find_task

    doc = yaml.safe_load(find_task(TASK).read_text())
    doc["sequence"] = [
        item for item in doc["sequence"] if (item.get("calibration") or {}).get("kind") != "fit"
    ]
    return TaskBundle.from_text(
        f"{TASK}.yaml", yaml.safe_dump(doc, sort_keys=False), source=f"{TASK} (without its fit)"
    )


def record(keep: Path | None, args: argparse.Namespace) -> tuple[CalibrationRecord, dict[str, Any]]:
    """Run the task's CoP path, reference and replay (no fit) in the noise-free sim,
    as one run of the sweep runner (the task's own world, noise and drift at 0)."""
    from proprio.sweep import RunSpec

    t0 = time.perf_counter()
    spec = RunSpec("record", recording_task(), {"loadcell_noise_n": "0", "loadcell_drift": "0"})
    with tempfile.TemporaryDirectory(prefix="bench_calibration_") as tmp:
        root = Path(tmp)
        (result,) = sweep_runs([spec], root, args)
        if result.status != "completed":
            raise RuntimeError(f"the recording run did not finish: {result.reason}")
        out = root / spec.path
        rec = load_data_file(out / DATA_FILE)
        if keep is not None:
            keep.mkdir(parents=True, exist_ok=True)
            shutil.copy2(out / DATA_FILE, keep / DATA_FILE)
    return rec, {"recorded_in_s": time.perf_counter() - t0, "task": TASK}


def task_fit_settings() -> tuple[tuple[float, float, float], float]:
    """``(weights, test_fraction)`` of the task's fit step: fit as the run does."""
    from proprio.runner import plan_for_display

    for step in plan_for_display(TASK).steps:
        if step.calibration is not None and step.calibration.kind == "fit":
            return tuple(step.calibration.weights), step.calibration.test_fraction  # type: ignore[return-value]
    return (1.0, 1.0, 1.0), DEFAULT_TEST_FRACTION


def _drifted(seed: int, d: float, nominal: np.ndarray) -> np.ndarray:
    rng = np.random.default_rng([seed, DRIFT_STREAM])
    u, v = rng.uniform(-1.0, 1.0, 8), rng.uniform(-1.0, 1.0, 8)
    return np.column_stack(
        [nominal[:, 0] * (1 + d * u), nominal[:, 1] + d * v * DRIFT_REFERENCE_LOAD_N]
    )


def synthesize(
    rec: CalibrationRecord, sigma: float, seed: int, d: float, nominal: np.ndarray
) -> tuple[CalibrationDataset, np.ndarray]:
    """The data set the sim would give at noise ``sigma`` and drift seed ``seed``."""
    f_ref = np.array([s.forces_n for s in rec.reference])
    f_rep = np.array([s.raw_v for s in rec.replay]) * nominal[:, 0] + nominal[:, 1]
    p_ref = np.array([s.positions_m for s in rec.reference])
    p_rep = np.array([s.positions_m for s in rec.replay])
    n = rec.reference[0].readings
    rng = np.random.default_rng([seed, 7919])
    per_posture = sigma / np.sqrt(n)
    fr = f_ref + rng.normal(0.0, per_posture, f_ref.shape)
    true = _drifted(seed, d, nominal)
    raw = (f_rep + rng.normal(0.0, per_posture, f_rep.shape) - true[:, 1]) / true[:, 0]
    grf = fr.sum(axis=1)
    cop = np.einsum("ki,kid->kd", fr, p_ref) / grf[:, None]
    ds = CalibrationDataset(
        raw_v=raw, positions_m=p_rep, grf_ref_n=grf, cop_ref_m=cop, forces_ref_n=fr
    )
    return ds, true


def run(args: argparse.Namespace) -> dict[str, Any]:
    if args.data:
        rec, meta = load_data_file(args.data), {"data": str(args.data)}
    else:
        rec, meta = record(Path(args.keep) if args.keep else None, args)
    # leave out what the Fit leaf leaves out: replayed postures whose shoes moved
    kept, excluded = usable_samples(rec)
    rec = replace(
        rec, reference=[rec.reference[k] for k in kept], replay=[rec.replay[k] for k in kept]
    )
    nominal = default_rig().nominal_calibration()
    weights, test_fraction = task_fit_settings()
    levels = []
    t0 = time.perf_counter()
    for sigma in args.noise:
        rows: dict[str, list[float]] = {}
        for seed in range(args.seeds):
            ds, true = synthesize(rec, sigma, seed, args.drift, nominal)
            rep = calibrate(ds, weights, test_fraction)
            train, test = split_train_test(ds, test_fraction)
            floor, floor_train = evaluate(true, test), evaluate(true, train)
            values = {
                "test_grf_initial_n": rep.test["initial"]["grf_mae_n"],
                "test_cop_initial_mm": rep.test["initial"]["cop_mae_mm"],
                "train_grf_calibrated_n": rep.train["calibrated"]["grf_mae_n"],
                "train_cop_calibrated_mm": rep.train["calibrated"]["cop_mae_mm"],
                "test_grf_calibrated_n": rep.test["calibrated"]["grf_mae_n"],
                "test_cop_calibrated_mm": rep.test["calibrated"]["cop_mae_mm"],
                "test_grf_floor_n": floor["grf_mae_n"],
                "test_cop_floor_mm": floor["cop_mae_mm"],
                "train_grf_floor_n": floor_train["grf_mae_n"],
                "train_cop_floor_mm": floor_train["cop_mae_mm"],
                "gain_error_max_rel": float(np.max(np.abs(rep.params[:, 0] / true[:, 0] - 1))),
            }
            for k, v in values.items():
                rows.setdefault(k, []).append(v)
        level: dict[str, Any] = {"loadcell_noise_n": sigma, "seeds": args.seeds}
        level.update({k: stats(v) for k, v in rows.items()})
        g, gf = np.median(rows["test_grf_calibrated_n"]), np.median(rows["test_grf_floor_n"])
        c, cf = np.median(rows["test_cop_calibrated_mm"]), np.median(rows["test_cop_floor_mm"])
        level["median_ratio_to_floor"] = {
            "grf": float(g / gf) if gf > 0 else None,
            "cop": float(c / cf) if cf > 0 else None,
        }
        levels.append(level)
    return {
        "benchmark": "calibration",
        **meta,
        "samples": len(rec.reference),
        "samples_left_out": int(excluded.size),  # a shoe moved > 2 mm (MAX_REPLAY_SHIFT_M)
        "readings_per_posture": rec.reference[0].readings,
        "drift": args.drift,
        "sim_default_noise_n": SIM_DEFAULT_NOISE_N,
        "test_fraction": test_fraction,
        "weights": list(weights),
        "levels": levels,
        "fit_s": time.perf_counter() - t0,
    }


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=int, default=5, help="drift/noise draws per level")
    p.add_argument(
        "--noise",
        type=float,
        nargs="+",
        default=list(DEFAULT_NOISE_LEVELS),
        help="load-cell noise std per reading (N)",
    )
    p.add_argument("--drift", type=float, default=DEFAULT_DRIFT, help="loadcell_drift d")
    p.add_argument("--data", type=Path, help="noise-free calibration_data.json to reuse")
    p.add_argument("--keep", type=Path, help="directory to keep the recording in")
    add_sweep_args(p)


if __name__ == "__main__":
    bench_main(__doc__.splitlines()[0], run, add_args)
