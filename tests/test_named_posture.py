"""``start_posture: NAME`` (a robot's named posture) and ``posture: [JOINT, ...]``.

A task file written once for every robot names the robot's stand posture
instead of its angles, and keeps joints near their start angles instead of
writing the NAO's numbers.  These run on the loader alone (no driver).
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from proprio.contracts import RigLayout
from proprio.sensing.rig import default_rig
from proprio.tasks import TaskError, load_task, resolve

LEGS = (
    "LHipRoll",
    "LHipPitch",
    "LKneePitch",
    "LAnklePitch",
    "LAnkleRoll",
    "RHipRoll",
    "RHipPitch",
    "RKneePitch",
    "RAnklePitch",
    "RAnkleRoll",
)
#: A robot with a yaw joint per hip and no HipYawPitch (as an OP3).
JOINTS = (*LEGS, "LHipYaw", "RHipYaw")
STAND = {j: 0.0 for j in JOINTS} | {
    "LHipPitch": -0.5,
    "RHipPitch": -0.5,
    "LKneePitch": 0.8,
    "RKneePitch": 0.8,
    "LAnklePitch": -0.4,
    "RAnklePitch": -0.4,
}
POSTURES = {"stand": STAND}

TASK = """\
name: t
start_posture: stand
sequence:
  - transition:
      name: slide
      base: right
      joints: [LHipPitch, LKneePitch]
      cop: null
      feet: {left: [0.01, 0.1, 0]}
      weights: {posture: 10.0}
      posture: [RKneePitch]
  - mirror: {of: slide, name: slide_mirrored}
"""


@pytest.fixture(scope="module")
def rig() -> RigLayout:
    return default_rig()


def _write(tmp_path: Path, text: str, name: str = "t.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_a_named_start_posture_is_the_robots(tmp_path: Path, rig: RigLayout) -> None:
    plan = resolve(
        load_task(_write(tmp_path, TASK)), joint_names=JOINTS, rig=rig, postures=POSTURES
    )
    assert plan.start_posture == STAND
    other = {"stand": {**STAND, "RKneePitch": 1.1}}
    replanned = resolve(
        load_task(_write(tmp_path, TASK)), joint_names=JOINTS, rig=rig, postures=other
    )
    assert replanned.start_posture["RKneePitch"] == 1.1


def test_a_posture_list_keeps_joints_at_their_start_angles(tmp_path: Path, rig: RigLayout) -> None:
    postures = {"stand": {**STAND, "RKneePitch": 0.83, "LKneePitch": 0.83}}
    plan = resolve(
        load_task(_write(tmp_path, TASK)), joint_names=JOINTS, rig=rig, postures=postures
    )
    slide, mirrored = plan.transitions
    assert slide.objective.term("posture").targets == {"RKneePitch": 0.83}
    assert mirrored.objective.term("posture").targets == {"LKneePitch": 0.83}


def test_an_unknown_posture_is_refused_with_file_line_and_value(
    tmp_path: Path, rig: RigLayout
) -> None:
    path = _write(tmp_path, TASK.replace("start_posture: stand", "start_posture: crouch"))
    with pytest.raises(TaskError) as err:
        resolve(load_task(path), joint_names=JOINTS, rig=rig, postures=POSTURES)
    text = str(err.value)
    assert f"{path}:2" in text and "'crouch'" in text and "stand" in text


def test_a_named_posture_outside_the_limits_is_refused(tmp_path: Path, rig: RigLayout) -> None:
    limits = {"LKneePitch": (0.0, 0.5)}
    with pytest.raises(TaskError, match="outside its joint limits"):
        resolve(
            load_task(_write(tmp_path, TASK)),
            joint_names=JOINTS,
            joint_limits=limits,
            rig=rig,
            postures=POSTURES,
        )


def test_a_posture_joint_outside_the_start_posture_is_refused(
    tmp_path: Path, rig: RigLayout
) -> None:
    text = TASK.replace("start_posture: stand", "start_posture: {LKneePitch: 0.8}")
    with pytest.raises(TaskError, match="RKneePitch is not in the start posture"):
        resolve(load_task(_write(tmp_path, text)), joint_names=JOINTS, rig=rig)


def test_a_posture_name_must_be_an_identifier(tmp_path: Path) -> None:
    with pytest.raises(TaskError, match="posture name"):
        load_task(_write(tmp_path, TASK.replace("start_posture: stand", "start_posture: 'a b'")))


def test_an_includer_overrides_single_joints_of_a_named_posture(
    tmp_path: Path, rig: RigLayout
) -> None:
    _write(tmp_path, TASK, "child.yaml")
    parent = _write(
        tmp_path,
        """\
        name: parent
        start_posture: {RKneePitch: 0.9}
        sequence:
          - include: {task: child.yaml}
        """,
        "parent.yaml",
    )
    plan = resolve(load_task(parent), joint_names=JOINTS, rig=rig, postures=POSTURES)
    assert plan.start_posture == {**STAND, "RKneePitch": 0.9}


def test_a_task_searching_a_joint_the_robot_lacks_is_refused(
    tmp_path: Path, rig: RigLayout
) -> None:
    """Refused while resolving, which the runner does before anything moves."""
    text = TASK.replace("joints: [LHipPitch, LKneePitch]", "joints: [LHipYawPitch, LKneePitch]")
    with pytest.raises(TaskError) as err:
        resolve(load_task(_write(tmp_path, text)), joint_names=JOINTS, rig=rig, postures=POSTURES)
    assert "LHipYawPitch" in str(err.value) and "unknown joint" in str(err.value)


@pytest.mark.parametrize("name", ["shift_cop", "walk", "walk_single_support"])
def test_the_shipped_tasks_resolve_for_a_robot_without_hip_yaw_pitch(
    name: str, rig: RigLayout
) -> None:
    """The shipped tasks name no joint a NAO has and a robot like the OP3 lacks."""
    plan = resolve(load_task(name), joint_names=JOINTS, rig=rig, postures=POSTURES)
    assert plan.start_posture == STAND
    kept = [p.targets for t in plan.transitions if (p := t.objective.term("posture")) is not None]
    assert all(v == 0.8 for targets in kept for v in targets.values())
