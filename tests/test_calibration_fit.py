"""Model-free self-calibration (Sec. V, Eqs. 11-15) on synthetic shoe data.

No simulator: a small generator builds what phase 1 and phase 2 of MFSC would
record.  Two shoes with cells at (+-0.075, +-0.043) about shoe centres at
y = +-0.056, jittering a little per sample (the replay is not exact), placed
somewhere off the world tag and rotated (the camera reports world-tag
positions); a Lissajous CoP path sweeping the double-support polygon; a total
load of 5.36 kg * g plus a 0.3 kg payload; per-cell loads from the least-norm
non-negative distribution consistent with the GRF and CoP.  The reference is
what accurate shoes measured in phase 1 (per-cell noise, camera noise);
phase 2 sees the same loads through drifted cells, ``S = (f - b) / a`` plus
noise.
"""

from __future__ import annotations

import functools
import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from proprio.sensing import calibration as cal
from proprio.sensing.calibration import (
    CALIBRATION_FORMAT,
    CalibrationDataError,
    CalibrationDataset,
    CalibrationFileError,
    CalibrationRejectedError,
    calibrate,
    commit_calibration,
    evaluate,
    fit,
    initial_guess,
    load_calibration,
    save_calibration,
    split_indices,
    split_train_test,
)

G = 9.81  # m/s^2
ROBOT_MASS_KG = 5.36
PAYLOAD_KG = 0.3  # mounted before phase 1 (the reading this module takes)
SHOE_Y_M = 0.056
CELL_OFFSETS_M = np.array([[0.075, 0.043], [0.075, -0.043], [-0.075, 0.043], [-0.075, -0.043]])
CELL_NOISE_N = 0.02  # per cell, after averaging a few readings
CAMERA_NOISE_M = 0.0002


def _rot(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def _distribute(n: float, cop: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Least-norm non-negative cell forces with sum n and CoP ``cop`` (constraint rows x1e3)."""
    centre = p.mean(axis=0)
    rel = (p - centre) / 0.1
    a = np.vstack([np.ones(len(p)), rel.T])
    b = n * np.array([1.0, *((cop - centre) / 0.1)])
    w = 1e3
    sol = lsq_linear(
        np.vstack([w * a, np.eye(len(p))]),
        np.concatenate([w * b, np.zeros(len(p))]),
        bounds=(0.0, np.inf),
    )
    return sol.x


def true_params(seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u, v = rng.uniform(-1.0, 1.0, 8), rng.uniform(-1.0, 1.0, 8)
    return np.column_stack([10.0 * (1.0 + 0.1 * u), -0.2 + 1.0 * v])


@functools.lru_cache(maxsize=8)
def make_truth(k: int = 240, seed: int = 0, *, cop_path: str = "sweep") -> dict[str, np.ndarray]:
    """True per-sample cell positions (world frame, m) and loads (N); cached, treat as read-only."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, k)
    if cop_path == "sweep":
        cop_r = np.column_stack(
            [0.05 * np.sin(2 * np.pi * 3 * t + 0.5), 0.085 * np.sin(2 * np.pi * 2 * t)]
        )
    elif cop_path == "left_only":  # stands on the left shoe throughout
        cop_r = np.column_stack(
            [0.05 * np.sin(2 * np.pi * 3 * t), SHOE_Y_M + 0.03 * np.sin(2 * np.pi * t)]
        )
    elif cop_path == "still":
        cop_r = np.tile([0.01, 0.005], (k, 1)) + rng.normal(0.0, 0.0003, (k, 2))
    else:
        raise ValueError(cop_path)
    robot_xy, robot_yaw = np.array([0.31, -0.12]), 0.2  # robot pose in the world-tag frame
    weight = (ROBOT_MASS_KG + PAYLOAD_KG) * G
    pos = np.empty((k, 8, 2))
    forces = np.empty((k, 8))
    for j in range(k):
        for s, sign in enumerate((1.0, -1.0)):
            centre = np.array([0.0, sign * SHOE_Y_M]) + rng.normal(0.0, 0.001, 2)
            cells = centre + CELL_OFFSETS_M @ _rot(rng.normal(0.0, 0.01)).T
            pos[j, 4 * s : 4 * s + 4] = cells
        if cop_path == "left_only":
            forces[j, :4] = _distribute(weight, cop_r[j], pos[j, :4])
            forces[j, 4:] = 0.0
        else:
            forces[j] = _distribute(weight, cop_r[j], pos[j])
    rot = _rot(robot_yaw)
    return {"positions": robot_xy + pos @ rot.T, "forces": forces}


def make_dataset(
    k: int = 240,
    seed: int = 0,
    *,
    params: np.ndarray | None = None,
    cell_noise_n: float = CELL_NOISE_N,
    camera_noise_m: float = CAMERA_NOISE_M,
    phase2_load_scale: float = 1.0,
    cop_path: str = "sweep",
    check_fittable: bool = True,
) -> CalibrationDataset:
    """Phase-1 reference + phase-2 raw voltages for the same postures."""
    rng = np.random.default_rng(seed + 100)
    truth = make_truth(k, seed, cop_path=cop_path)
    params = true_params() if params is None else params
    f_true, p_true = truth["forces"], truth["positions"]
    # Phase 1: accurate shoes and the camera measure the reference.
    f_ref = f_true + rng.normal(0.0, cell_noise_n, f_true.shape)
    p_ref = p_true + rng.normal(0.0, camera_noise_m, p_true.shape)
    n_ref = f_ref.sum(axis=1)
    c_ref = np.einsum("ki,kid->kd", f_ref, p_ref) / n_ref[:, None]
    # Phase 2: the same postures (loads scaled if a payload was added in between).
    f2 = phase2_load_scale * f_true
    raw = (f2 - params[:, 1]) / params[:, 0] + rng.normal(0.0, cell_noise_n, f2.shape) / params[
        :, 0
    ]
    p2 = p_true + rng.normal(0.0, camera_noise_m, p_true.shape)
    return CalibrationDataset(
        raw_v=raw,
        positions_m=p2,
        grf_ref_n=n_ref,
        cop_ref_m=c_ref,
        forces_ref_n=f_ref,
        check_fittable=check_fittable,
    )


@pytest.fixture(scope="module")
def dataset() -> CalibrationDataset:
    return make_dataset()


@pytest.fixture(scope="module")
def report(dataset: CalibrationDataset) -> cal.CalibrationReport:
    return calibrate(dataset)


def _arrays(ds: CalibrationDataset) -> dict[str, np.ndarray]:
    return {
        name: np.array(getattr(ds, name))
        for name in ("raw_v", "positions_m", "grf_ref_n", "cop_ref_m", "forces_ref_n")
    }


# --------------------------------------------------------------------------- accuracy


def test_fit_recovers_the_shoes_to_the_noise_floor(report: cal.CalibrationReport) -> None:
    assert report.fit.success, report.fit.message
    test, train = report.test["calibrated"], report.train["calibrated"]
    # Paper: ~0.09 N and ~0.8 mm after MFSC.
    assert test["grf_mae_n"] < 0.09
    assert test["cop_mae_mm"] < 0.8
    # Noise floor: reference and phase-2 cells each add 0.02 N, so the GRF error
    # has std 0.02 * sqrt(16) = 0.08 N and MAE 0.08 * sqrt(2 / pi) = 0.064 N.
    floor = CELL_NOISE_N * 4.0 * np.sqrt(2.0 / np.pi)
    assert test["grf_mae_n"] < 1.25 * floor
    # No over-fitting: held-out errors are like training errors.
    assert test["grf_mae_n"] < 1.5 * train["grf_mae_n"]
    assert test["cop_mae_mm"] < 1.5 * train["cop_mae_mm"]


def test_initial_guess_is_much_worse_than_the_fit(report: cal.CalibrationReport) -> None:
    for part in (report.train, report.test):
        assert part["initial"]["grf_mae_n"] > 5 * part["calibrated"]["grf_mae_n"]
        # The CoP is a ratio, so a shared (a0, b0) is already closer there (~6x).
        assert part["initial"]["cop_mae_mm"] > 4 * part["calibrated"]["cop_mae_mm"]


def test_fitted_parameters_are_the_true_ones(report: cal.CalibrationReport) -> None:
    truth = true_params()
    np.testing.assert_allclose(report.params[:, 0], truth[:, 0], rtol=5e-3)
    np.testing.assert_allclose(report.params[:, 1], truth[:, 1], atol=0.05)


def test_report_dict_has_exactly_the_documented_keys(report: cal.CalibrationReport) -> None:
    d = json.loads(json.dumps(report.to_dict()))
    assert set(d) == {
        "train",
        "test",
        "params",
        "initial_guess",
        "n_train",
        "n_test",
        "weights",
        "fit",
    }
    for part in ("train", "test"):
        assert set(d[part]) == {"initial", "calibrated"}
        for which in ("initial", "calibrated"):
            assert set(d[part][which]) == {"grf_mae_n", "cop_mae_mm"}
    assert set(d["fit"]) == {"success", "message", "nfev", "cost"}
    assert np.array(d["params"]).shape == (8, 2)
    assert len(d["initial_guess"]) == 2 and len(d["weights"]) == 3
    assert d["n_train"] + d["n_test"] == 240 and d["n_test"] == 72


def test_initial_guess_is_exact_for_identical_cells_and_frame_invariant() -> None:
    same = np.tile([9.5, 0.4], (8, 1))
    ds = make_dataset(params=same, cell_noise_n=0.0, camera_noise_m=0.0)
    a0, b0 = initial_guess(ds)
    assert a0 == pytest.approx(9.5, rel=1e-9) and b0 == pytest.approx(0.4, abs=1e-8)
    # Moving the world tag must not change the guess on drifted cells either.
    drifted = make_dataset()
    arrays = _arrays(drifted)
    shift = np.array([2.0, -3.0])
    moved = CalibrationDataset(
        **{
            **arrays,
            "positions_m": arrays["positions_m"] + shift,
            "cop_ref_m": arrays["cop_ref_m"] + shift,
        }
    )
    np.testing.assert_allclose(initial_guess(moved), initial_guess(drifted), rtol=1e-9)


def test_analytic_jacobian_matches_finite_differences(dataset: CalibrationDataset) -> None:
    small = dataset.subset(np.arange(0, 240, 12), check_fittable=True)
    problem = cal._Problem(small, (1.0, 2.0, 0.5))
    zeta = true_params(seed=7).ravel() + 0.1
    jac = problem.jacobian(zeta)
    h = 1e-6
    fd = np.column_stack(
        [
            (problem.residuals(zeta + h * e) - problem.residuals(zeta - h * e)) / (2 * h)
            for e in np.eye(zeta.size)
        ]
    )
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-6)


def test_fit_is_not_fooled_by_a_bad_start(dataset: CalibrationDataset) -> None:
    train, _ = split_train_test(dataset)
    result = fit(train, x0=np.tile([20.0, 3.0], (8, 1)))
    assert result.success
    np.testing.assert_allclose(result.params, true_params(), rtol=1e-2, atol=0.05)


def test_weights_are_validated(dataset: CalibrationDataset) -> None:
    with pytest.raises(ValueError, match="non-negative"):
        fit(dataset, weights=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="no scale"):
        fit(dataset, weights=(0.0, 1.0, 0.0))


def test_payload_added_after_the_reference_is_absorbed_silently() -> None:
    """Why the reference must be recorded with the payload on: Eq. 12 cannot see it.

    A payload at the centre of mass scales every cell's load by (W + P) / W;
    the gains absorb that exactly, so the fit matches the reference as well as
    ever while every gain is off by W / (W + P).
    """
    weight = (ROBOT_MASS_KG + PAYLOAD_KG) * G
    extra = 0.2 * G  # a 200 g camera mounted between phase 1 and phase 2
    scale = (weight + extra) / weight
    rep = calibrate(make_dataset(phase2_load_scale=scale))
    assert rep.fit.success
    assert rep.test["calibrated"]["grf_mae_n"] < 0.09  # looks perfect ...
    np.testing.assert_allclose(
        rep.params[:, 0], true_params()[:, 0] / scale, rtol=5e-3
    )  # ... is not


# --------------------------------------------------------------------------- split


def test_block_split_is_deterministic_contiguous_and_disjoint() -> None:
    train, test = split_indices(100, 0.3, seed=4)
    train2, test2 = split_indices(100, 0.3, seed=4)
    np.testing.assert_array_equal(test, test2)
    np.testing.assert_array_equal(train, train2)
    assert test.size == 30 and train.size == 70
    assert np.all(np.diff(test) == 1)
    assert set(train).isdisjoint(test) and set(train) | set(test) == set(range(100))
    for mode in ("interleaved", "random"):
        tr, te = split_indices(100, 0.3, seed=4, mode=mode)  # type: ignore[arg-type]
        assert te.size == 30 and set(tr).isdisjoint(te)
    with pytest.raises(ValueError, match="test_fraction"):
        split_indices(100, 1.0)
    with pytest.raises(ValueError, match="mode"):
        split_indices(100, 0.3, mode="shuffled")  # type: ignore[arg-type]


def test_split_names_itself_when_the_training_part_is_unusable(dataset: CalibrationDataset) -> None:
    small = dataset.subset(np.arange(12), check_fittable=True)
    with pytest.raises(CalibrationDataError, match="training split"):
        split_train_test(small, 0.5)


# --------------------------------------------------------------------------- data errors


def test_too_few_samples(dataset: CalibrationDataset) -> None:
    with pytest.raises(CalibrationDataError, match=r"only 5 sample\(s\).*at least 10"):
        dataset.subset(np.arange(5), check_fittable=True)


def test_one_foot_only() -> None:
    with pytest.raises(CalibrationDataError, match="right shoe carries almost no load"):
        make_dataset(cop_path="left_only")


def test_no_cop_variation() -> None:
    with pytest.raises(CalibrationDataError, match="reference CoP barely moves"):
        make_dataset(cop_path="still")


@pytest.mark.parametrize("name", ["raw_v", "positions_m", "grf_ref_n", "cop_ref_m", "forces_ref_n"])
def test_nan_anywhere_is_refused(dataset: CalibrationDataset, name: str) -> None:
    arrays = _arrays(dataset)
    arrays[name].reshape(240, -1)[7, 0] = np.nan
    with pytest.raises(CalibrationDataError, match=r"NaN or infinite.*sample 7"):
        CalibrationDataset(**arrays)


def test_wrong_shapes_and_lengths(dataset: CalibrationDataset) -> None:
    arrays = _arrays(dataset)
    with pytest.raises(
        CalibrationDataError, match=r"raw voltages S \(raw_v\) must have shape \(K, 8\)"
    ):
        CalibrationDataset(**{**arrays, "raw_v": arrays["raw_v"][:, :7]})
    with pytest.raises(CalibrationDataError, match="has 239 samples"):
        CalibrationDataset(**{**arrays, "grf_ref_n": arrays["grf_ref_n"][:-1]})


def test_stuck_cell(dataset: CalibrationDataset) -> None:
    arrays = _arrays(dataset)
    arrays["raw_v"][:, 5] = 0.7
    with pytest.raises(
        CalibrationDataError, match=r"cell 5 \(right shoe, front_right\).*never changes"
    ):
        CalibrationDataset(**arrays)


def test_reference_forces_must_add_up_to_the_grf(dataset: CalibrationDataset) -> None:
    arrays = _arrays(dataset)
    arrays["forces_ref_n"] /= G  # kg, not N
    with pytest.raises(CalibrationDataError, match="do not add up"):
        CalibrationDataset(**arrays)


def test_zero_reference_grf(dataset: CalibrationDataset) -> None:
    arrays = _arrays(dataset)
    arrays["grf_ref_n"][3] = 0.0
    with pytest.raises(CalibrationDataError, match="CoP is undefined"):
        CalibrationDataset(**arrays)


def test_evaluation_only_sets_may_be_degenerate_but_fit_refuses_them() -> None:
    ds = make_dataset(cop_path="left_only", check_fittable=False)
    assert set(evaluate(true_params(), ds)) == {"grf_mae_n", "cop_mae_mm"}
    with pytest.raises(CalibrationDataError, match="right shoe"):
        fit(ds)


# --------------------------------------------------------------------------- files


def test_file_round_trip(tmp_path: Path, report: cal.CalibrationReport) -> None:
    path = save_calibration(
        tmp_path / "cal.json", report.params, meta={"rig": "sim", "n": np.int64(3)}
    )
    np.testing.assert_array_equal(load_calibration(path), report.params)
    doc = json.loads(path.read_text())
    assert doc["format"] == CALIBRATION_FORMAT and doc["meta"] == {"rig": "sim", "n": 3}
    assert [p.name for p in tmp_path.iterdir()] == ["cal.json"]  # no temp file left


def test_a_calibrate_report_file_is_accepted(tmp_path: Path, report: cal.CalibrationReport) -> None:
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps(report.to_dict()))
    np.testing.assert_allclose(load_calibration(path), report.params)
    failed = report.to_dict()
    failed["fit"]["success"] = False
    path.write_text(json.dumps(failed))
    with pytest.raises(CalibrationFileError, match="failed fit"):
        load_calibration(path)


GOOD_PARAMS = [[10.0, -0.2]] * 8


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("{not json", "not valid JSON"),
        ("[1, 2]", "expected a JSON object"),
        (json.dumps({"format": CALIBRATION_FORMAT}), "missing key 'params'"),
        (json.dumps({"params": GOOD_PARAMS}), "neither a calibration file"),
        (json.dumps({"format": "other/9", "params": GOOD_PARAMS}), "unknown format"),
        (json.dumps({"format": CALIBRATION_FORMAT, "params": GOOD_PARAMS[:7]}), r"shape \(7, 2\)"),
        (json.dumps({"format": CALIBRATION_FORMAT, "params": [[1.0, 2.0, 3.0]] * 8}), "shape"),
        (json.dumps({"format": CALIBRATION_FORMAT, "params": [["10", "0"]] * 8}), "number pairs"),
        (
            json.dumps({"format": CALIBRATION_FORMAT, "params": [[np.nan, 0.0]] + GOOD_PARAMS[1:]}),
            "NaN",
        ),
        (
            json.dumps({"format": CALIBRATION_FORMAT, "params": [[0.0, 1.0]] + GOOD_PARAMS[1:]}),
            r"gain a is zero for cell 0 \(left shoe, front_left\)",
        ),
    ],
)
def test_bad_files_are_refused_with_path_and_problem(
    tmp_path: Path, text: str, problem: str
) -> None:
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(CalibrationFileError, match=problem) as info:
        load_calibration(path)
    assert str(path) in str(info.value)


def test_missing_file_is_refused_with_path(tmp_path: Path) -> None:
    with pytest.raises(CalibrationFileError, match="cannot read") as info:
        load_calibration(tmp_path / "none.json")
    assert "none.json" in str(info.value)


def test_save_refuses_bad_params_and_keeps_the_old_file(tmp_path: Path) -> None:
    path = save_calibration(tmp_path / "cal.json", GOOD_PARAMS)
    before = path.read_bytes()
    with pytest.raises(CalibrationFileError, match="refusing to write"):
        save_calibration(path, [[0.0, 0.0]] * 8)
    with pytest.raises(CalibrationFileError, match="refusing to write"):
        save_calibration(path, GOOD_PARAMS, meta={"x": float("nan")})
    assert path.read_bytes() == before


def test_crash_during_replace_leaves_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = save_calibration(tmp_path / "cal.json", GOOD_PARAMS)
    before = path.read_bytes()

    def crash(src: object, dst: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(CalibrationFileError, match="No space left"):
        save_calibration(path, [[11.0, 0.1]] * 8)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["cal.json"]


def test_commit_writes_a_good_fit(tmp_path: Path, report: cal.CalibrationReport) -> None:
    path = commit_calibration(tmp_path / "cal.json", report, meta={"note": "bench"})
    np.testing.assert_allclose(load_calibration(path), report.params)
    meta = json.loads(path.read_text())["meta"]
    assert meta["note"] == "bench" and meta["report"]["fit"]["success"] is True


def test_commit_refuses_a_failed_fit_and_keeps_the_old_file(
    tmp_path: Path, report: cal.CalibrationReport
) -> None:
    path = save_calibration(tmp_path / "cal.json", GOOD_PARAMS, meta={"old": True})
    before = path.read_bytes()
    failed = replace(report, fit=replace(report.fit, success=False, message="max_nfev reached"))
    with pytest.raises(CalibrationRejectedError, match="did not succeed.*max_nfev"):
        commit_calibration(path, failed)
    worse = replace(
        report, test={**report.test, "calibrated": {"grf_mae_n": 9.0, "cop_mae_mm": 0.1}}
    )
    with pytest.raises(CalibrationRejectedError, match="test set.*worse.*grf_mae_n"):
        commit_calibration(path, worse)
    traded = replace(
        report, train={**report.train, "calibrated": {"grf_mae_n": 9.0, "cop_mae_mm": 0.1}}
    )
    with pytest.raises(CalibrationRejectedError, match="training set.*worse.*grf_mae_n 9 >"):
        commit_calibration(path, traded)
    assert path.read_bytes() == before
