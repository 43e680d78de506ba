"""Mirroring joint names and postures with a MirrorRule (proprio.tasks.mirroring)."""

from __future__ import annotations

import pytest

from proprio.tasks.mirroring import mirror_joint_name, mirror_posture, mirror_side
from proprio.tasks.plan import MirrorRule

RULE = MirrorRule()


def test_names_swap_sides():
    assert mirror_joint_name("LHipRoll", RULE) == "RHipRoll"
    assert mirror_joint_name("RKneePitch", RULE) == "LKneePitch"
    assert mirror_joint_name("HeadYaw", RULE) == "HeadYaw"


def test_roll_and_yaw_negate_pitch_does_not():
    p = {"LHipRoll": 0.1, "LAnkleRoll": -0.2, "LHipPitch": -0.3, "RKneePitch": 0.5, "HeadYaw": 0.2}
    assert mirror_posture(p, RULE) == {
        "RHipRoll": -0.1,
        "RAnkleRoll": 0.2,
        "RHipPitch": -0.3,
        "LKneePitch": 0.5,
        "HeadYaw": -0.2,
    }


def test_mirroring_twice_is_the_identity():
    p = {"LHipRoll": 0.1, "RHipRoll": -0.05, "LHipYawPitch": -0.2, "RAnklePitch": 0.3}
    assert mirror_posture(mirror_posture(p, RULE), RULE) == pytest.approx(p)


def test_custom_prefixes():
    rule = MirrorRule(left_prefix="left_", right_prefix="right_", negate=("hip_roll",))
    assert mirror_posture({"left_hip_roll": 0.2, "right_knee": 1.0}, rule) == {
        "right_hip_roll": -0.2,
        "left_knee": 1.0,
    }


def test_colliding_mirror_raises():
    with pytest.raises(ValueError, match="two joints"):
        # an empty right prefix maps LHipRoll onto the unprefixed HipRoll
        mirror_posture({"LHipRoll": 0.1, "HipRoll": 0.2}, MirrorRule(right_prefix=""))


def test_sides():
    assert mirror_side("left") == "right" and mirror_side("right") == "left"
