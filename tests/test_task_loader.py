"""Resolving task files into Plans: values, mirroring, repetition, composition.

Resolve-time errors (unknown joints and parameters, references, limits, the
support polygon) are checked like load-time ones: file, path, value and line
(marked ``# <-- error`` in each bad file under ``tests/data/tasks``).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from proprio.behaviours import ascii_tree, build_tree
from proprio.contracts import RigLayout
from proprio.drivers.nao_joints import NAO_POSTURES
from proprio.sensing.rig import default_rig
from proprio.tasks import (
    LoadedTask,
    MirrorRule,
    Plan,
    TaskError,
    TransitionSpec,
    find_task,
    load_task,
    mirror_posture,
    required_measurements,
    resolve,
    shipped_tasks,
    validate_file,
)
from proprio.tasks.mirroring import other_side

DATA = Path(__file__).resolve().parent / "data" / "tasks"
ROOT = Path(__file__).resolve().parents[1]

NAO_JOINTS: tuple[str, ...] = (
    "HeadYaw",
    "HeadPitch",
    "LHipYawPitch",
    "LHipRoll",
    "LHipPitch",
    "LKneePitch",
    "LAnklePitch",
    "LAnkleRoll",
    "RHipYawPitch",
    "RHipRoll",
    "RHipPitch",
    "RKneePitch",
    "RAnklePitch",
    "RAnkleRoll",
    "LShoulderPitch",
    "LShoulderRoll",
    "LElbowYaw",
    "LElbowRoll",
    "LWristYaw",
    "RShoulderPitch",
    "RShoulderRoll",
    "RElbowYaw",
    "RElbowRoll",
    "RWristYaw",
)
#: Only the limits the tests need: LHipRoll as NAOqi reports it.
LIMITS = {"LHipRoll": (-0.379472, 0.790477), "LHipPitch": (-1.535889, 0.484090)}


@pytest.fixture(scope="module")
def rig() -> RigLayout:
    return default_rig()


def marked_line(path: Path) -> int:
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if "# <-- error" in line:
            return number
    raise AssertionError(f"{path.name} has no '# <-- error' marker")


def plan_of(path: Path | str, rig: RigLayout, **kwargs: object) -> Plan:
    return resolve(
        load_task(path),
        joint_names=NAO_JOINTS,
        joint_limits=LIMITS,
        rig=rig,
        postures=NAO_POSTURES,
        **kwargs,  # type: ignore[arg-type]
    )


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


# ------------------------------------------------------------------ resolve errors

RESOLVE_ERRORS = [
    (
        "bad_joint.yaml",
        "sequence[0].transition.joints[1]",
        "'LAnkleRol'",
        "did you mean 'LAnkleRoll'",
    ),
    (
        "bad_group.yaml",
        "sequence[0].transition.joints",
        "'rolls'",
        "unknown joint group 'rolls'; did you mean 'roll'",
    ),
    ("bad_group_member.yaml", "joint_groups.roll[1]", "'LHipRool'", "unknown joint"),
    (
        "bad_param_unknown.yaml",
        "sequence[0].transition.cop[1]",
        "'ww'",
        "unknown parameter 'ww'; did you mean 'w'",
    ),
    ("bad_param_order.yaml", "parameters.W", "'2*w'", "used before it is defined"),
    ("bad_div_zero.yaml", "sequence[0].transition.cop[1]", "'w/zero'", "division by zero"),
    (
        "bad_duplicate_name.yaml",
        "sequence[1].transition.name",
        "'a_b'",
        "duplicate transition name",
    ),
    ("bad_mirror_of.yaml", "sequence[1].mirror.of", "'a_bb'", "did you mean 'a_b'"),
    ("bad_mirror_forward.yaml", "sequence[0].mirror.of", "'a_b'", "names no earlier transition"),
    ("bad_warm_from.yaml", "sequence[1].transition.warm.from", "'a_c'", "did you mean 'a_b'"),
    (
        "bad_profile_unknown.yaml",
        "sequence[0].transition.profile",
        "'swya'",
        "unknown profile 'swya'; did you mean 'sway'",
    ),
    (
        "bad_profile_extends.yaml",
        "profiles.slide.extends",
        "'sawy'",
        "unknown profile 'sawy'; did you mean 'sway'",
    ),
    (
        "bad_profile_cycle.yaml",
        "profiles.tilt.extends",
        "'sway'",
        "profiles extend each other in a cycle: sway -> lean -> tilt -> sway",
    ),
    ("bad_start_posture.yaml", "start_posture.LHipRoll", "1.5", "outside its joint limits"),
    ("bad_start_posture_joint.yaml", "start_posture.LHipRol", "'LHipRol'", "unknown joint"),
    (
        "bad_cop_outside.yaml",
        "sequence[0].transition.cop",
        "[0.2, 0.0]",
        "outside the support polygon",
    ),
    (
        "bad_cop_lifted.yaml",
        "sequence[0].transition.cop",
        "'w'",
        "support polygon of the right shoe",
    ),
    ("bad_base_target.yaml", "sequence[0].transition.feet.right", "0.01", "floating base"),
    ("bad_mirror_joint.yaml", "sequence[1].mirror.of", "'a_b'", "'XHipRoll'"),
    ("bad_empty_sequence.yaml", "sequence", "", "no steps"),
]


@pytest.mark.parametrize(("name", "path", "value", "problem"), RESOLVE_ERRORS)
def test_value_errors_name_file_line_path_and_value(
    rig: RigLayout, name: str, path: str, value: str, problem: str
) -> None:
    task = load_task(DATA / name)  # structurally fine
    with pytest.raises(TaskError) as info:
        resolve(task, joint_names=NAO_JOINTS, joint_limits=LIMITS, rig=rig)
    message = str(info.value)
    assert name in message
    assert f": {path}: " in message
    assert value in message
    assert problem in message
    assert info.value.line == marked_line(DATA / name), message


def test_missing_measured_parameter(rig: RigLayout) -> None:
    task = load_task(DATA / "ok_minimal.yaml")
    with pytest.raises(TaskError) as info:
        resolve(task, measured={"torso_height": 0.3}, joint_names=NAO_JOINTS, rig=rig)
    message = str(info.value)
    assert "ok_minimal.yaml:4" in message
    assert "parameters.w" in message
    assert "missing measured parameter" in message
    assert "half_foot_spacing" in message


def test_measured_values_replace_nominal_ones(rig: RigLayout) -> None:
    task = load_task(DATA / "ok_minimal.yaml")
    assert required_measurements(task) == {"half_foot_spacing"}
    nominal = resolve(task, joint_names=NAO_JOINTS, rig=rig)
    assert nominal.parameters == pytest.approx({"w": 0.056, "W": 0.112})
    # foot_spacing alone is enough: w is half of it
    plan = resolve(task, measured={"foot_spacing": 0.12}, joint_names=NAO_JOINTS, rig=rig)
    assert plan.parameters == pytest.approx({"w": 0.06, "W": 0.12})
    left = plan.transitions[0].objective.feet_targets["left"]
    assert left == pytest.approx((0.0, 0.12, 0.0, 0.0, 0.0, 0.0))
    plan = resolve(task, measured={"half_foot_spacing": 0.05}, joint_names=NAO_JOINTS, rig=rig)
    assert plan.parameters["W"] == pytest.approx(0.1)


def test_parameter_cycle_through_an_include_is_reported(tmp_path: Path, rig: RigLayout) -> None:
    write(
        tmp_path,
        "child.yaml",
        """\
        name: child
        parameters: {x: 1.0, y: x}
        sequence: []
        """,
    )
    parent = write(
        tmp_path,
        "parent.yaml",
        """\
        name: parent
        parameters: {x: y}
        sequence:
          - include: {task: child.yaml}
          - transition: {name: a, base: right, joints: [LHipRoll], cop: [0, 0]}
        """,
    )
    with pytest.raises(TaskError, match="cycle"):
        plan_of(parent, rig)


def test_limits_accept_joint_limit_objects(rig: RigLayout) -> None:
    from proprio.contracts import JointLimit

    limits = {"LHipRoll": JointLimit("LHipRoll", -0.3, 0.7, 4.0)}
    task = load_task(DATA / "bad_start_posture.yaml")
    with pytest.raises(TaskError, match=r"\[-0.3000, 0.7000\]"):
        resolve(task, joint_names=NAO_JOINTS, joint_limits=limits, rig=rig)
    # no limits: no limit check
    assert resolve(task, joint_names=NAO_JOINTS, rig=rig).start_posture["LHipRoll"] == 1.5


# ------------------------------------------------------------------------ mirroring


def test_mirror_swaps_sides_and_negates_y_roll_yaw(tmp_path: Path, rig: RigLayout) -> None:
    path = write(
        tmp_path,
        "mirror.yaml",
        """\
        name: mirror_math
        parameters: {w: 0.056, W: 2*w}
        defaults:
          perturbation_rad: 0.02
          weights: {cop: [1, 2], foot: [1, 2, 3, 4, 5, 6]}
        sequence:
          - transition:
              name: a_b
              base: right
              joints: [LHipRoll, RAnklePitch, HeadYaw]
              cop: [0.01, 0.02]
              feet:
                left: [0.03, W, 0, 0.1, 0.2, 0.3]
                right: [0, 0, 0, 0.05, 0.06, 0]
              advance_m: 0.01
              max_step_rad: 0.07
          - mirror: {of: a_b, name: e_f}
          - mirror: {of: e_f, name: back, perturbation_rad: 0.03}
        """,
    )
    plan = plan_of(path, rig)
    a_b, e_f, back = plan.transitions
    assert e_f.objective.base_side == "left"
    assert e_f.joints == ("RHipRoll", "LAnklePitch", "HeadYaw")
    assert e_f.objective.cop_target_m == pytest.approx((0.01, -0.02))
    assert e_f.objective.feet_targets["right"] == pytest.approx(
        (0.03, -0.112, 0.0, -0.1, 0.2, -0.3)
    )
    assert e_f.objective.feet_targets["left"] == pytest.approx((0, 0, 0, -0.05, 0.06, 0))
    assert (e_f.start_from, e_f.mirror) == ("a_b", True)
    assert (a_b.start_from, a_b.mirror) == (None, False)
    # settings and advance carry over; weights are per axis, so they do not flip
    assert e_f.max_step_rad == 0.07 and e_f.perturbation_rad == 0.02
    assert e_f.objective.feet.weight == (1, 2, 3, 4, 5, 6) and e_f.objective.cop.weight == (1, 2)
    assert e_f.planned_advance_m == 0.01
    assert plan.planned_distance_m == pytest.approx(0.03)
    # mirroring twice is the identity on targets; overrides apply to the mirror
    assert back.objective == a_b.objective
    assert back.joints == a_b.joints
    assert back.perturbation_rad == 0.03 and back.max_step_rad == 0.07
    assert (back.start_from, back.mirror) == ("e_f", True)


def test_mirror_posture_negates_roll_and_yaw_joints() -> None:
    rule = MirrorRule()
    posture = {
        "LHipRoll": 0.1,
        "LHipPitch": -0.4,
        "RAnkleRoll": -0.05,
        "HeadYaw": 0.2,
        "HeadPitch": 0.1,
    }
    assert mirror_posture(posture, rule) == pytest.approx(
        {"RHipRoll": -0.1, "RHipPitch": -0.4, "LAnkleRoll": 0.05, "HeadYaw": -0.2, "HeadPitch": 0.1}
    )
    assert mirror_posture(mirror_posture(posture, rule), rule) == pytest.approx(posture)


def test_custom_mirror_rule_is_used_and_reported(tmp_path: Path, rig: RigLayout) -> None:
    path = write(
        tmp_path,
        "rule.yaml",
        """\
        name: rule
        mirror: {negate: [HipRoll]}
        sequence:
          - transition: {name: a, base: right, joints: [LHipRoll], cop: [0, 0]}
        """,
    )
    plan = plan_of(path, rig)
    assert plan.mirror_rule == MirrorRule(negate=("HipRoll",))


# ------------------------------------------------------------------------ repeating


def test_repeat_unrolls_with_suffixes_warm_starts_and_steps(tmp_path: Path, rig: RigLayout) -> None:
    path = write(
        tmp_path,
        "repeat.yaml",
        """\
        name: repeat
        parameters: {s: 0.02}
        sequence:
          - transition: {name: first, base: right, joints: [LHipRoll], cop: [0, 0]}
          - repeat:
              times: 3
              sequence:
                - transition:
                    name: go
                    base: left
                    joints: [LHipPitch]
                    cop: [0, 0]
                    advance_m: s
                    warm: {from: first}
                - mirror: {of: go, name: og}
                - calibration: {kind: record_reference, source: go}
          - transition: {name: last, base: right, joints: [LHipRoll], cop: [0, 0]}
        """,
    )
    plan = plan_of(path, rig)
    t = plan.transitions
    assert [x.name for x in t] == ["first", "go", "og", "go@2", "og@2", "go@3", "og@3", "last"]
    assert [x.step_index for x in t] == [0, 1, 1, 2, 2, 3, 3, 4]
    assert [(x.start_from, x.mirror) for x in t] == [
        (None, False),
        ("first", False),
        ("go", True),
        ("go", False),
        ("og", False),
        ("go", False),
        ("og", False),
        (None, False),
    ]
    assert t[3].objective == t[1].objective and t[4].objective == t[2].objective
    assert plan.planned_distance_m == pytest.approx(6 * 0.02)
    kinds = [("T" if s.transition else "C") for s in plan.steps]
    assert kinds == ["T", "T", "T", "C"] * 1 + ["T", "T", "C"] * 2 + ["T"]


def _subtree(text: str, name: str) -> str:
    """The lines of transition ``name``'s subtree in an ``ascii_tree`` rendering."""
    return text[text.index(f"SetObjective {name}\n") : text.index(f"StoreSolution {name}\n")]


def test_repeat_warm_pick_latest_starts_from_the_latest_of_a_motion_or_its_mirror(
    tmp_path: Path, rig: RigLayout
) -> None:
    path = write(
        tmp_path,
        "latest.yaml",
        """\
        name: latest
        sequence:
          - transition: {name: first, base: right, joints: [LHipRoll], cop: [0, 0]}
          - repeat:
              times: 3
              warm: {pick: latest}
              sequence:
                - transition: {name: go, base: left, joints: [LHipPitch], cop: [0, 0]}
                - mirror: {of: go, name: og}
                - transition: {name: alone, base: left, joints: [LHipPitch], cop: [0, 0]}
        """,
    )
    plan = plan_of(path, rig)
    t = plan.transitions
    assert [(x.name, x.start_from, x.mirror) for x in t] == [
        ("first", None, False),
        ("go", None, False),
        ("og", "go", True),
        ("alone", None, False),
        # the previous iteration's mirror, mirrored back; then the mirror of that
        ("go@2", "og", True),
        ("og@2", "go@2", True),
        ("alone@2", "alone", False),
        ("go@3", "og@2", True),
        ("og@3", "go@3", True),
        ("alone@3", "alone@2", False),
    ]
    assert t[4].objective == t[1].objective and t[5].objective == t[2].objective
    # each repetition's subtree replays its source, mirrored
    text = ascii_tree(build_tree(plan))
    assert "MirrorStoredTrajectory og\n" in _subtree(text, "go@2")
    assert "MirrorStoredTrajectory go@2\n" in _subtree(text, "og@2")
    assert "MirrorStoredTrajectory" not in _subtree(text, "alone@2")


def test_repeat_warm_pick_names_the_field_and_value_when_wrong(
    tmp_path: Path, rig: RigLayout
) -> None:
    path = write(
        tmp_path,
        "bad_warm_pick.yaml",
        """\
        name: bad
        sequence:
          - repeat:
              times: 2
              warm: {pick: last}
              sequence:
                - transition: {name: go, base: left, joints: [LHipPitch], cop: [0, 0]}
        """,
    )
    with pytest.raises(TaskError) as err:
        plan_of(path, rig)
    text = str(err.value)
    assert "bad_warm_pick.yaml" in text and "repeat.warm.pick" in text and "'last'" in text


def test_transition_warm_pick_latest_replays_the_last_cycle_of_its_motion(
    tmp_path: Path, rig: RigLayout
) -> None:
    # a closing step after a repeat: "latest" replays the last solved instance of
    # its motion or of its mirror (here the mirror's), "named" exactly warm.from
    path = write(
        tmp_path,
        "close.yaml",
        """\
        name: close
        sequence:
          - repeat:
              times: 2
              warm: {pick: latest}
              sequence:
                - transition: {name: go, base: left, joints: [LHipPitch], cop: [0, 0]}
                - mirror: {of: go, name: og}
          - transition: {name: close, base: left, joints: [LHipPitch], cop: [0, 0],
                         warm: {from: go, pick: latest}}
          - transition: {name: close_named, base: left, joints: [LHipPitch], cop: [0, 0],
                         warm: {from: go}}
        """,
    )
    plan = plan_of(path, rig)
    t = {x.name: x for x in plan.transitions}
    assert (t["close"].start_from, t["close"].mirror) == ("og@2", True)
    assert (t["close_named"].start_from, t["close_named"].mirror) == ("go", False)
    assert "MirrorStoredTrajectory og@2\n" in _subtree(ascii_tree(build_tree(plan)), "close")


def test_transition_warm_pick_without_warm_from_is_an_error(tmp_path: Path, rig: RigLayout) -> None:
    path = write(
        tmp_path,
        "bad_transition_warm_pick.yaml",
        """\
        name: bad
        sequence:
          - transition: {name: go, base: left, joints: [LHipPitch], cop: [0, 0],
                         warm: {pick: latest}}
        """,
    )
    with pytest.raises(TaskError) as err:
        plan_of(path, rig)
    text = str(err.value)
    assert "bad_transition_warm_pick.yaml" in text and "transition.warm.pick" in text
    assert "'latest'" in text and "give warm.from too" in text


def test_nested_repeats_get_unique_names(tmp_path: Path, rig: RigLayout) -> None:
    path = write(
        tmp_path,
        "nested.yaml",
        """\
        name: nested
        sequence:
          - repeat:
              times: 2
              sequence:
                - transition: {name: outer, base: right, joints: [LHipRoll], cop: [0, 0]}
                - repeat:
                    times: 2
                    sequence:
                      - transition: {name: inner, base: right, joints: [LHipRoll], cop: [0, 0]}
        """,
    )
    names = [t.name for t in plan_of(path, rig).transitions]
    assert names == ["outer", "inner", "inner@1.2", "outer@2", "inner@2.1", "inner@2.2"]
    assert len(set(names)) == len(names)


def test_references_may_name_a_repetition(tmp_path: Path, rig: RigLayout) -> None:
    path = write(
        tmp_path,
        "ref.yaml",
        """\
        name: ref
        sequence:
          - repeat:
              times: 2
              sequence:
                - transition: {name: a, base: right, joints: [LHipRoll], cop: [0, 0]}
          - mirror: {of: a@2, name: b}
        """,
    )
    assert plan_of(path, rig).transitions[-1].start_from == "a@2"


# ---------------------------------------------------------------------- composition


def test_include_composes_sequences_and_merges_under_the_includer(rig: RigLayout) -> None:
    task = load_task(DATA / "include_parent.yaml")
    assert isinstance(task, LoadedTask)
    assert [p.name for p in task.files()] == [
        "include_parent.yaml",
        "shift_cop.yaml",
        "include_child.yaml",
    ]
    plan = plan_of(task.path, rig)
    names = [t.name for t in plan.transitions]
    assert names == ["a_b", "child_step", "child_step_mirrored"]
    # the includer's s wins, and the child's targets use it
    assert plan.parameters["s"] == 0.05
    assert plan.parameters["half"] == pytest.approx(0.025)
    child = plan.transitions[1]
    assert child.objective.feet_targets["left"][:3] == pytest.approx((0.05, 0.112, 0.0))
    assert child.objective.cop_target_m == pytest.approx((0.025, 0.0))
    # defaults merge per field: step from the parent, kind from the child, the rest from
    # shift_cop (included first), perturbation from the child (included later)
    assert child.optimizer.step == 2.0e-3
    assert child.optimizer.kind == "armijo"
    assert child.perturbation_rad == 0.02
    assert child.convergence.max_updates == 30
    assert plan.driver_options == {"sim": {"realtime": "false", "seed": "7"}}
    # start posture from shift_cop, the mirror reaches into an included transition
    assert plan.start_posture["LKneePitch"] == 0.70
    assert plan.transitions[2].start_from == "child_step"
    assert plan.planned_distance_m == pytest.approx(2 * 0.025)


def test_including_the_same_file_twice_collides_on_names(tmp_path: Path, rig: RigLayout) -> None:
    path = write(
        tmp_path,
        "twice.yaml",
        """\
        name: twice
        sequence:
          - include: {task: shift_cop}
          - include: {task: shift_cop}
        """,
    )
    with pytest.raises(TaskError) as info:
        plan_of(path, rig)
    assert "shift_cop.yaml" in str(info.value)
    assert "duplicate transition name 'a_b'" in str(info.value)


def test_include_inside_a_repeat_is_suffixed(tmp_path: Path, rig: RigLayout) -> None:
    path = write(
        tmp_path,
        "rep_inc.yaml",
        """\
        name: rep_inc
        sequence:
          - repeat:
              times: 2
              sequence:
                - include: {task: shift_cop}
        """,
    )
    plan = plan_of(path, rig)
    assert [t.name for t in plan.transitions] == ["a_b", "a_b@2"]
    assert plan.transitions[1].start_from == "a_b"


def test_errors_in_included_files_name_the_included_file(tmp_path: Path, rig: RigLayout) -> None:
    (tmp_path / "sub").mkdir()
    write(
        tmp_path,
        "sub/inner.yaml",
        """\
        name: inner
        sequence:
          - transition: {name: a, base: right, joints: [LHipRol], cop: [0, 0]}
        """,
    )
    outer = write(
        tmp_path,
        "outer.yaml",
        """\
        name: outer
        sequence:
          - include: {task: sub/inner.yaml}
        """,
    )
    with pytest.raises(TaskError) as info:
        plan_of(outer, rig)
    assert "inner.yaml:3" in str(info.value)
    assert "sequence[0].transition.joints[0]" in str(info.value)


def test_calibration_and_hardware_change_steps(tmp_path: Path, rig: RigLayout) -> None:
    path = write(
        tmp_path,
        "mfsc.yaml",
        """\
        name: mfsc
        sequence:
          - include: {task: shift_cop}
          - calibration: {kind: record_reference, source: a_b, samples_per_posture: 5}
          - hardware_change: {description: mount the camera on the head}
          - calibration: {kind: replay, source: a_b}
          - calibration: {kind: fit, test_fraction: 0.25, weights: [1, 2, 3]}
        """,
    )
    steps = plan_of(path, rig).steps
    assert steps[1].calibration is not None
    assert steps[1].calibration.kind == "record_reference"
    assert steps[1].calibration.samples_per_posture == 5
    assert steps[2].hardware_change is not None
    assert steps[2].hardware_change.description == "mount the camera on the head"
    assert steps[4].calibration is not None and steps[4].calibration.weights == (1, 2, 3)


# ---------------------------------------------------------------------- shipped tasks


def test_registry_lists_and_finds_the_shipped_tasks() -> None:
    shipped = shipped_tasks()
    assert {"shift_cop", "walk", "walk_single_support"} <= set(shipped)
    assert find_task("walk") == shipped["walk"]
    assert find_task(shipped["walk"]) == shipped["walk"]
    with pytest.raises(TaskError, match="did you mean"):
        find_task("walk_single")


@pytest.mark.parametrize("name", ["shift_cop", "walk", "walk_single_support"])
def test_shipped_tasks_validate_against_nao_and_the_default_rig(name: str, rig: RigLayout) -> None:
    plan = validate_file(
        shipped_tasks()[name],
        joint_names=NAO_JOINTS,
        rig=rig,
        joint_limits=LIMITS,
        postures=NAO_POSTURES,
    )
    assert plan.name == name
    assert plan.transitions
    assert plan.description
    assert set(plan.start_posture) <= set(NAO_JOINTS)
    for t in plan.transitions:
        assert set(t.joints) <= set(NAO_JOINTS)
        assert t.perturbation_rad > 0 and t.max_step_rad > 0


def test_shift_cop_is_table_one_a_to_b(rig: RigLayout) -> None:
    (t,) = validate_file(
        "shift_cop", joint_names=NAO_JOINTS, rig=rig, postures=NAO_POSTURES
    ).transitions
    assert t.objective.base_side == "right"
    assert set(t.joints) == {"LHipRoll", "LAnkleRoll", "RHipRoll", "RAnkleRoll"}
    # Table I's C_d = [0, 0], moved d inside the right shoe's centre (towards the
    # left foot): at the centre itself the roll joints are at NAO's limits.
    d = validate_file(
        "shift_cop", joint_names=NAO_JOINTS, rig=rig, postures=NAO_POSTURES
    ).parameters["d"]
    assert 0.0 < d <= 0.02
    assert t.objective.cop_target_m == pytest.approx((0.0, d))
    assert t.objective.feet_targets["left"] == pytest.approx((0, 0.112, 0, 0, 0, 0))


def _shares(t: TransitionSpec) -> dict[str, float]:
    """The load-share targets of a transition ({} without that term)."""
    load = t.objective.term("load")
    return {} if load is None else dict(load.targets)


def test_walk_makes_at_least_four_steps_and_ends_with_feet_together(rig: RigLayout) -> None:
    plan = validate_file("walk", joint_names=NAO_JOINTS, rig=rig, postures=NAO_POSTURES)
    t = plan.transitions
    s, w = plan.parameters["s"], plan.parameters["w"]
    assert [x.name for x in t[:4]] == ["a_b", "b_unload", "b_d", "d_e"]
    assert _shares(t[1]) == {"left": 0.0}  # unloaded where it stands
    assert t[1].objective.feet_targets["left"][:3] == pytest.approx((0, 2 * w, 0))
    assert t[2].objective.feet_targets["left"][:3] == pytest.approx((s, 2 * w, 0))
    assert t[3].objective.cop_target_m == pytest.approx((s / 2, w))
    # the weight shifts sway: one roll joint searched, the other three follow
    assert t[0].joints == ("LHipRoll",)
    assert {f for f, _, _ in t[0].coupled} == {"LAnkleRoll", "RHipRoll", "RAnkleRoll"}
    # the later shifts also lean (both ankle pitches, both hip pitches at -1),
    # and the mirror swaps the sides of every coupling
    onto_left = next(x for x in t if x.name == "onto_left")
    assert onto_left.joints == ("LHipRoll", "LAnklePitch")
    assert set(onto_left.coupled) >= {
        ("RAnklePitch", "LAnklePitch", 1.0),
        ("LHipPitch", "LAnklePitch", -1.0),
        ("RHipPitch", "LAnklePitch", -1.0),
    }
    onto_right = next(x for x in t if x.name == "onto_right")
    assert onto_right.joints == ("RHipRoll", "RAnklePitch") and onto_right.mirror
    assert ("LHipPitch", "RAnklePitch", -1.0) in set(onto_right.coupled)
    footsteps = [x for x in t if x.planned_advance_m > 0]
    assert len(footsteps) >= 4
    # every slide (mirrored ones too) keeps the free shoe flat -- its roll and
    # pitch weigh as much as its position, so no edge of it digs in -- and
    # the plates apart
    for slide in footsteps:
        assert slide.objective.feet.weight[3:5] == slide.objective.feet.weight[:2], slide.name
    # every unload (a shoe's share to 0 where it stands) keeps the plates
    # apart too: a shoe that still carries some weight slips with the probes
    unloads = [x for x in t if x.planned_advance_m == 0.0 and set(_shares(x).values()) == {0.0}]
    assert len(unloads) >= 6
    for x in footsteps + unloads:
        gap = x.objective.term("clearance")
        assert gap.min_gap_m == pytest.approx(plan.parameters["gap"]), x.name
        assert gap.weight > 0.0, x.name
    assert plan.planned_distance_m == pytest.approx(sum(x.planned_advance_m for x in t))
    assert any(x.mirror for x in t)
    last = t[-1].objective
    other = "right" if last.base_side == "left" else "left"
    assert last.feet_targets[other][0] == pytest.approx(0.0)  # feet side by side


def test_walk_single_support_lifts_the_foot(rig: RigLayout) -> None:
    plan = validate_file(
        "walk_single_support", joint_names=NAO_JOINTS, rig=rig, postures=NAO_POSTURES
    )
    t = plan.transitions
    b_c = next(x for x in t if x.name == "b_c")
    assert b_c.objective.feet_targets["left"][2] == pytest.approx(plan.parameters["h"])
    lift_left = next(x for x in t if x.name == "lift_left")
    assert lift_left.mirror and lift_left.objective.base_side == "right"
    lifts = [
        i
        for i, x in enumerate(t)
        if x.objective.feet_targets[other_side(x.objective.base_side)][2] > 0.0
    ]
    assert len(lifts) >= 4
    for i in lifts:
        lift, before, after = t[i], t[i - 1], t[i + 1]
        side = other_side(lift.objective.base_side)
        # the foot comes off the floor unloaded where it stands (as walk.yaml's
        # unloads), and the step that follows puts it down
        assert _shares(before) == {side: 0.0}, lift.name
        assert before.objective.feet_targets[side][2] == pytest.approx(0.0)
        assert after.objective.feet_targets[side][2] == pytest.approx(0.0)
        assert after.planned_advance_m > 0.0, after.name
        # the lift and the placement keep the free shoe flat and the plates
        # apart, as walk.yaml's slides do
        for x in (lift, after):
            assert x.objective.feet.weight[3:5] == x.objective.feet.weight[:2], x.name
            gap = x.objective.term("clearance")
            assert gap.min_gap_m == pytest.approx(plan.parameters["gap"])
            assert gap.weight > 0.0
    # the first weight shift sways (one roll joint searched, three follow)
    assert t[0].joints == ("LHipRoll",)
    assert {f for f, _, _ in t[0].coupled} == {"LAnkleRoll", "RHipRoll", "RAnkleRoll"}


def test_the_tasks_package_imports_no_simulator() -> None:
    code = "import sys, tasks, tasks.loader; print('mujoco' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "False"
