"""Shoe clearance: the gap between the two plates, from shoe poses and the rig outline."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_tags import look_at, render_rig, shoe_pose

from proprio.behaviours.blackboard import TransitionResult
from proprio.runner import shoes_touch
from proprio.sensing.clearance import SHOES_TOUCH_M, polygon_gap_m, shoe_gap_m
from proprio.sensing.pipeline import measure
from proprio.sensing.rig import default_rig

RIG = default_rig()
#: The simulated rig's plates: 170 x 100 mm, centred on the shoe frame.
HALF_WIDTH_M = 0.050


def _pose(x: float, y: float, yaw_deg: float = 0.0) -> np.ndarray:
    return shoe_pose(x, y, 0.0, (0.0, 0.0, yaw_deg))


@pytest.mark.parametrize(
    ("spacing_m", "gap_m"),
    [(0.112, 0.012), (0.105, 0.005), (0.100, 0.0), (0.090, 0.0), (0.0, 0.0)],
)
def test_parallel_shoes_gap_is_spacing_minus_plate_width(spacing_m: float, gap_m: float) -> None:
    feet = {"left": _pose(0.2, spacing_m), "right": _pose(0.2, 0.0)}
    assert shoe_gap_m(RIG, feet) == pytest.approx(gap_m, abs=1e-9)


def test_a_yawed_shoe_closes_the_gap_at_its_corner() -> None:
    """Yawing the left shoe 10 deg about its centre brings a corner 85 sin(10 deg) mm closer."""
    feet = {"left": _pose(0.0, 0.130, 10.0), "right": _pose(0.0, 0.0)}
    c, s = np.cos(np.radians(10.0)), np.sin(np.radians(10.0))
    inner_corner_y = 0.130 - (0.085 * s + HALF_WIDTH_M * c)
    assert shoe_gap_m(RIG, feet) == pytest.approx(inner_corner_y - HALF_WIDTH_M, abs=1e-9)


def test_shoes_one_behind_the_other_measure_along_x() -> None:
    feet = {"left": _pose(0.200, 0.0), "right": _pose(0.0, 0.0)}
    assert shoe_gap_m(RIG, feet) == pytest.approx(0.200 - 0.170, abs=1e-9)


def test_polygon_gap_contained_and_disjoint() -> None:
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert polygon_gap_m(square, 0.25 * square + 0.3) == 0.0  # inside, no edge crossing
    assert polygon_gap_m(square, square + [3.0, 4.0]) == pytest.approx(np.hypot(2.0, 3.0))
    with pytest.raises(ValueError, match="vertices"):
        polygon_gap_m(square[:2], square)
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        polygon_gap_m(square.ravel(), square)


def test_the_measurement_reports_the_gap_vision_sees() -> None:
    feet = {"left": _pose(0.20, 0.108), "right": _pose(0.20, 0.0)}
    image = render_rig(RIG, feet, look_at((0.60, 0.05, 0.42), (0.16, 0.0, 0.0)))
    cal = RIG.nominal_calibration()
    raw = (np.full(8, 6.0) - cal[:, 1]) / cal[:, 0]
    m = measure(raw, image, RIG, cal, "right")
    assert m.shoe_gap_m == pytest.approx(0.008, abs=1e-3)


def test_a_result_with_touching_shoes_is_flagged() -> None:
    def result(gap: float | None) -> TransitionResult:
        return TransitionResult(
            "b_d", 1, 12, 1.0, 0.5, True, "min_improvement", 1.0, 30.0, shoe_gap_mm=gap
        )

    assert shoes_touch(result(0.0)) and shoes_touch(result(1000.0 * SHOES_TOUCH_M))
    assert not shoes_touch(result(5.0)) and not shoes_touch(result(None))
    assert TransitionResult.from_dict(result(0.0).to_dict()).shoe_gap_mm == 0.0
