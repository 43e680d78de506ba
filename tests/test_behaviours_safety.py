"""Clamping commands and checking measurements (behaviours.safety)."""

from __future__ import annotations

import math

import pytest
from fakes import make_measurement

from proprio.behaviours.safety import (
    FALL_TILT_RAD,
    MIN_SUPPORT_LOAD_N,
    SafetyAbort,
    UnknownJointError,
    bound_step,
    check_measurement,
    clamp_to_limits,
    safe_targets,
    tilt_rad,
)
from proprio.contracts import ImuSample, JointLimit

LIMITS = {"A": JointLimit("A", -0.5, 0.3, 5.0), "B": JointLimit("B", -1.0, 1.0, 5.0)}


def test_clamp_to_limits_clips_and_names_the_joints():
    out, clipped = clamp_to_limits({"A": 0.4, "B": -0.2}, LIMITS)
    assert out == {"A": 0.3, "B": -0.2}
    assert clipped == ("A",)


def test_clamp_unknown_joint_raises():
    with pytest.raises(UnknownJointError):
        clamp_to_limits({"C": 0.0}, LIMITS)


def test_bound_step_keeps_targets_near_the_base():
    out, bounded = bound_step({"A": 0.25, "B": -0.4}, {"A": 0.0, "B": -0.35}, 0.1)
    assert out == {"A": pytest.approx(0.1), "B": pytest.approx(-0.4)}
    assert bounded == ("A",)


def test_safe_targets_respects_both_bounds():
    base = {"A": 0.28, "B": 0.0}
    out, clamped = safe_targets({"A": 0.5, "B": -0.5}, base, LIMITS, 0.1)
    assert out["A"] == pytest.approx(0.3)  # step bound allows 0.38, the limit 0.3
    assert out["B"] == pytest.approx(-0.1)
    assert set(clamped) == {"A", "B"}


def test_tilt_combines_roll_and_pitch():
    assert tilt_rad(ImuSample(0.0, 0.3, 0.0)) == pytest.approx(0.3)
    assert tilt_rad(ImuSample(0.0, 0.3, 0.4)) == pytest.approx(
        math.acos(math.cos(0.3) * math.cos(0.4))
    )


def test_fall_is_detected_from_tilt():
    ok = ImuSample(0.0, FALL_TILT_RAD - 0.01, 0.0)
    check_measurement(make_measurement(), ok, "right")
    with pytest.raises(SafetyAbort) as e:
        check_measurement(make_measurement(), ImuSample(0.0, 0.0, FALL_TILT_RAD + 0.01), "right")
    assert e.value.kind == "fallen"


def test_unloaded_support_foot_aborts():
    m = make_measurement(grf_side_n={"left": 50.0, "right": MIN_SUPPORT_LOAD_N / 2})
    with pytest.raises(SafetyAbort) as e:
        check_measurement(m, ImuSample(0.0, 0.0, 0.0), "right")
    assert e.value.kind == "support_unloaded" and "right" in e.value.reason
    check_measurement(m, ImuSample(0.0, 0.0, 0.0), "left")  # the loaded foot is fine


def test_undefined_cop_aborts_with_its_reason():
    m = make_measurement(cop=None, cop_undefined_reason="total load 0.3 N")
    with pytest.raises(SafetyAbort) as e:
        check_measurement(m, ImuSample(0.0, 0.0, 0.0), "right")
    assert e.value.kind == "cop_undefined" and "0.3 N" in e.value.reason


def test_tilt_is_reported_before_other_problems():
    m = make_measurement(cop=None, grf_side_n={"left": 0.0, "right": 0.0})
    with pytest.raises(SafetyAbort) as e:
        check_measurement(m, ImuSample(0.0, 1.0, 0.0), "right")
    assert e.value.kind == "fallen"


def test_one_fall_threshold_for_every_layer() -> None:
    """The drivers end a move "fallen" at the tilt the behaviours stop a search at."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    defined = [
        str(p.relative_to(root))
        for p in root.rglob("*.py")
        if "tests" not in p.parts and re.search(r"^\s*FALL_TILT_RAD\s*=", p.read_text(), re.M)
    ]
    assert defined == ["proprio/contracts.py"], defined
