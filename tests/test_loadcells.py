"""Load cells: calibration, GRF and the CoP of Eq. 2 on hand-computed examples."""

from __future__ import annotations

import numpy as np
import pytest

from proprio.sensing.loadcells import (
    MIN_LOAD_N,
    UNLOADED_FOOT_N,
    average_raw,
    cop,
    cop_both_shoes,
    cop_shoe,
    forces_from_raw,
    grf,
    grf_per_side,
    loaded_sides,
    shoe_forces,
    validate_calibration,
)
from proprio.sensing.measurement import SensingError, UndefinedCopError
from proprio.sensing.rig import default_rig

RIG = default_rig()
#: a 4-cell rectangle: front-left, front-right, rear-left, rear-right
SHOE = np.array([[0.075, 0.043], [0.075, -0.043], [-0.075, 0.043], [-0.075, -0.043]])


def test_forces_from_raw_is_affine_per_cell():
    cal = np.column_stack([np.arange(1.0, 9.0), np.arange(8.0) * -0.1])
    raw = np.linspace(0.0, 0.7, 8)
    np.testing.assert_allclose(forces_from_raw(raw, cal), cal[:, 0] * raw + cal[:, 1])
    batch = np.vstack([raw, 2 * raw, 0 * raw])
    out = forces_from_raw(batch, cal)
    assert out.shape == (3, 8)
    np.testing.assert_allclose(out[1], cal[:, 0] * 2 * raw + cal[:, 1])
    np.testing.assert_allclose(out[2], cal[:, 1])


def test_flat_mfsc_vector_is_accepted():
    zeta = np.array([10.0, -0.2] * 8)
    np.testing.assert_allclose(validate_calibration(zeta), RIG.nominal_calibration())


@pytest.mark.parametrize(
    ("raw", "cal", "match"),
    [
        (np.zeros(7), np.ones((8, 2)), r"raw_v must have shape \(8,\)"),
        (np.zeros((2, 3, 8)), np.ones((8, 2)), "raw_v must have shape"),
        (np.zeros((0, 8)), np.ones((8, 2)), "raw_v must have shape"),
        (np.zeros(8), np.ones((8, 3)), r"calibration must have shape \(8, 2\)"),
        (np.zeros(8), np.ones(15), "calibration must have shape"),
        (np.zeros(8), np.zeros((8, 2)), "gains a must be non-zero"),
        (np.full(8, np.nan), np.ones((8, 2)), "NaN"),
    ],
)
def test_bad_shapes_give_clear_errors(raw, cal, match):
    with pytest.raises(ValueError, match=match):
        forces_from_raw(raw, cal)


def test_average_raw():
    samples = np.array([[1.0] * 8, [3.0] * 8])
    np.testing.assert_allclose(average_raw(samples), [2.0] * 8)
    np.testing.assert_allclose(average_raw(np.arange(8.0)), np.arange(8.0))


def test_grf_total_and_per_side():
    f = np.array([1.0, 2.0, 3.0, 4.0, 10.0, 0.0, 0.0, 5.0])
    assert grf(f) == pytest.approx(25.0)
    np.testing.assert_allclose(grf(np.vstack([f, 2 * f])), [25.0, 50.0])
    assert grf_per_side(f) == {"left": pytest.approx(10.0), "right": pytest.approx(15.0)}
    np.testing.assert_allclose(shoe_forces(f, "right"), [10.0, 0.0, 0.0, 5.0])
    with pytest.raises(ValueError, match="side must be one of"):
        shoe_forces(f, "middle")  # type: ignore[arg-type]


def test_cop_eq2_hand_examples():
    # all load on the two front cells -> CoP midway between them
    np.testing.assert_allclose(cop([10.0, 10.0, 0.0, 0.0], SHOE), [0.075, 0.0], atol=1e-15)
    # equal load -> rectangle centre
    np.testing.assert_allclose(cop([5.0] * 4, SHOE), [0.0, 0.0], atol=1e-15)
    # 3:1 front-left : rear-right -> (0.75*0.075 + 0.25*-0.075, 0.75*0.043 + 0.25*-0.043)
    np.testing.assert_allclose(cop([3.0, 0.0, 0.0, 1.0], SHOE), [0.0375, 0.0215])


def test_cop_both_shoes_hand_example():
    # left shoe centred at y=+0.05, right at y=-0.05 (cells already in one frame)
    positions = np.vstack([SHOE + [0.0, 0.05], SHOE + [0.0, -0.05]])
    f = np.array([10.0, 10.0, 10.0, 10.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(cop_both_shoes(f, positions), [0.0, 0.05], atol=1e-15)
    f = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 30.0, 10.0])  # right shoe, rear cells 3:1
    np.testing.assert_allclose(cop_both_shoes(f, positions), [-0.075, 0.043 / 2 - 0.05])
    f = np.full(8, 5.0)
    np.testing.assert_allclose(cop_both_shoes(f, positions), [0.0, 0.0], atol=1e-15)


def test_cop_is_literal_with_negative_cell_forces():
    # a drifted cell reading -1 N is kept, as Eq. 2 states
    np.testing.assert_allclose(cop([11.0, -1.0, 0.0, 0.0], SHOE), [0.075, 0.043 * 12 / 10])


@pytest.mark.parametrize("forces", [np.zeros(8), np.full(8, 0.1), np.array([5, -5, 0, 0] * 2)])
def test_cop_undefined_when_unloaded(forces):
    positions = RIG.cell_positions()
    with pytest.raises(UndefinedCopError, match="below 1 N") as info:
        cop_both_shoes(forces.astype(float), positions)
    assert isinstance(info.value, SensingError)
    assert "both shoes" in str(info.value)


def test_cop_of_one_unloaded_foot_is_undefined_but_the_total_is_not():
    f = np.array([0.1, 0.1, 0.0, 0.2, 20.0, 20.0, 10.0, 10.0])
    with pytest.raises(UndefinedCopError, match="left shoe"):
        cop_shoe(f, SHOE, "left")
    np.testing.assert_allclose(cop_shoe(f, SHOE, "right"), [0.075 * 20 / 60, 0.0], atol=1e-15)
    np.testing.assert_allclose(cop_shoe(f, RIG.cell_positions(), "right"), [0.025, 0.0], atol=1e-15)
    assert loaded_sides(f) == ("right",)
    assert loaded_sides(np.full(8, 1.0)) == ("left", "right")
    assert loaded_sides(np.zeros(8)) == ()
    # the both-shoe CoP is defined and never NaN
    c = cop_both_shoes(f, np.vstack([SHOE, SHOE]))
    assert np.all(np.isfinite(c))


def test_thresholds_and_shape_checks():
    assert 0.0 < MIN_LOAD_N < UNLOADED_FOOT_N
    with pytest.raises(ValueError, match=r"positions must have shape \(4, 2\)"):
        cop([1.0, 2.0, 3.0, 4.0], np.zeros((3, 2)))
    with pytest.raises(ValueError, match="forces must have shape"):
        cop(np.zeros((2, 4)), SHOE)
    with pytest.raises(ValueError, match=r"forces must have shape \(8,\)"):
        cop_both_shoes(np.ones(4), SHOE)
    with pytest.raises(ValueError, match="min_load_n must be positive"):
        cop([1.0] * 4, SHOE, min_load_n=0.0)
    with pytest.raises(ValueError, match=r"positions must have shape \(4, 2\) or \(8, 2\)"):
        cop_shoe(np.ones(8), np.zeros((5, 2)), "left")
