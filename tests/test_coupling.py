"""Coupled joints: followers move with their searched joint, in every leaf and in the loader."""

from __future__ import annotations

import dataclasses
import textwrap
from pathlib import Path

import py_trees
import pytest
from fakes import FakeDriver, bb, roll_spec, start_search, tick_statuses
from py_trees.common import Status

from proprio.behaviours.blackboard import KEY_COMMANDED, absolute_key
from proprio.behaviours.coupling import expand_coupled, follower_path
from proprio.behaviours.perturb import Perturb
from proprio.behaviours.solution import StoreSolution
from proprio.behaviours.store import StoredSolution, TrajectoryStore
from proprio.contracts import JointLimit
from proprio.sensing.rig import default_rig
from proprio.tasks import TaskError, load_task, resolve

#: The NAO's lateral sway, searched with LHipRoll alone.
SWAY = (
    ("LAnkleRoll", "LHipRoll", -1.0),
    ("RHipRoll", "LHipRoll", 1.0),
    ("RAnkleRoll", "LHipRoll", -1.0),
)


def limits(**ranges: tuple[float, float]) -> dict[str, JointLimit]:
    return {n: JointLimit(n, lo, hi, 5.0) for n, (lo, hi) in ranges.items()}


# ------------------------------------------------------------------ expand_coupled


def test_followers_move_by_ratio_times_the_leaders_change() -> None:
    current = {"LHipRoll": 0.1, "LAnkleRoll": -0.05, "RHipRoll": 0.2, "RAnkleRoll": 0.0}
    out = expand_coupled({"LHipRoll": 0.13}, SWAY, current, {})
    assert out == pytest.approx(
        {"LHipRoll": 0.13, "LAnkleRoll": -0.08, "RHipRoll": 0.23, "RAnkleRoll": -0.03}
    )


def test_a_follower_is_clipped_at_its_limit() -> None:
    out = expand_coupled(
        {"LHipRoll": 0.3},
        (("LAnkleRoll", "LHipRoll", -1.0),),
        {"LHipRoll": 0.0, "LAnkleRoll": -0.2},
        limits(LAnkleRoll=(-0.39, 0.77)),
    )
    assert out["LAnkleRoll"] == pytest.approx(-0.39)


def test_without_its_leader_a_follower_is_not_commanded() -> None:
    out = expand_coupled({"LKneePitch": 0.5}, SWAY, {"LKneePitch": 0.4}, {})
    assert out == {"LKneePitch": 0.5}


def test_a_commanded_follower_is_refused() -> None:
    with pytest.raises(ValueError, match="LAnkleRoll is both commanded and coupled"):
        expand_coupled(
            {"LHipRoll": 0.1, "LAnkleRoll": 0.0}, SWAY, {"LHipRoll": 0.0, "LAnkleRoll": 0.0}, {}
        )


# ------------------------------------------------------------------ in a leaf


def test_a_probe_moves_the_followers_and_the_invariant_holds() -> None:
    d = FakeDriver(polls_per_move=0, initial={"LHipRoll": 0.05, "LAnkleRoll": -0.05})
    spec = dataclasses.replace(roll_spec(joints=("LHipRoll",), perturbation_rad=0.02), coupled=SWAY)
    start_search(d, spec)
    leaf = Perturb("LHipRoll", +1)
    leaf.setup(driver=d)
    assert tick_statuses(leaf, 5) == [Status.SUCCESS]
    assert d.commands[-1] == pytest.approx(
        {"LHipRoll": 0.07, "LAnkleRoll": -0.07, "RHipRoll": 0.02, "RAnkleRoll": -0.02}
    )
    # back to the base point: every follower returns with its leader
    back = Perturb("LHipRoll", -1)
    back.setup(driver=d)
    tick_statuses(back, 5)
    assert d.commands[-1] == pytest.approx(
        {"LHipRoll": 0.03, "LAnkleRoll": -0.03, "RHipRoll": -0.02, "RAnkleRoll": 0.02}
    )
    for cmd in d.commands:
        assert cmd["LAnkleRoll"] + cmd["LHipRoll"] == pytest.approx(0.0)


# ------------------------------------------------------------------ task files

NAO_JOINTS = (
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

TASK = """\
    name: sway
    parameters: {{W: 0.112}}
    sequence:
      - transition:
          name: shift
          base: right
          joints: {joints}
          coupled: {coupled}
          cop: [0, 0.015]
          feet: {{left: [0, W, 0], right: [0, 0, 0]}}
      - mirror: {{of: shift, name: shift_back}}
    """


def plan_for(tmp_path: Path, joints: str, coupled: str):
    path = tmp_path / "sway.yaml"
    path.write_text(textwrap.dedent(TASK.format(joints=joints, coupled=coupled)))
    return resolve(load_task(path), joint_names=NAO_JOINTS, rig=default_rig())


def test_coupled_joints_resolve_and_mirror(tmp_path: Path) -> None:
    plan = plan_for(
        tmp_path,
        "[LHipRoll, LKneePitch]",
        "{LAnkleRoll: {joint: LHipRoll, ratio: -1}, "
        "LAnklePitch: {joint: LKneePitch, ratio: -0.5}, "
        "RAnklePitch: {joint: LHipRoll, ratio: 0.25}}",
    )
    shift, back = plan.transitions
    assert shift.coupled == (
        ("LAnkleRoll", "LHipRoll", -1.0),
        ("LAnklePitch", "LKneePitch", -0.5),
        ("RAnklePitch", "LHipRoll", 0.25),
    )
    # both rolls negate (ratio kept), pitch-pitch keeps, pitch following a roll flips
    assert back.joints == ("RHipRoll", "RKneePitch")
    assert back.coupled == (
        ("RAnkleRoll", "RHipRoll", -1.0),
        ("RAnklePitch", "RKneePitch", -0.5),
        ("LAnklePitch", "RHipRoll", -0.25),
    )


@pytest.mark.parametrize(
    ("coupled", "path", "problem"),
    [
        ("{LHipRoll: {joint: LKneePitch, ratio: 1}}", "coupled.LHipRoll", "is searched"),
        (
            "{LAnkleRoll: {joint: RHipRoll, ratio: 1}}",
            "coupled.LAnkleRoll.joint",
            "must follow one of the searched joints",
        ),
        ("{LAnkleRol: {joint: LHipRoll, ratio: 1}}", "coupled.LAnkleRol", "unknown joint"),
        ("{LAnkleRoll: {joint: LHipRoll, ratio: 0}}", "coupled.LAnkleRoll.ratio", "ratio of 0"),
    ],
)
def test_bad_couplings_name_the_path(tmp_path: Path, coupled: str, path: str, problem: str) -> None:
    with pytest.raises(TaskError) as err:
        plan_for(tmp_path, "[LHipRoll]", coupled)
    text = str(err.value)
    assert "sway.yaml" in text and f"sequence[0].transition.{path}" in text
    assert problem in text


def test_a_coupling_without_a_ratio_is_a_schema_error(tmp_path: Path) -> None:
    with pytest.raises(TaskError, match=r"coupled\.LAnkleRoll\.ratio"):
        plan_for(tmp_path, "[LHipRoll]", "{LAnkleRoll: {joint: LHipRoll}}")


def test_the_tree_names_the_joints_that_follow_a_probe(tmp_path: Path) -> None:
    from proprio.behaviours.builder import build_tree

    plan = plan_for(tmp_path, "[LHipRoll]", "{LAnkleRoll: {joint: LHipRoll, ratio: -1}}")
    names = [b.name for b in build_tree(plan).root.iterate()]
    assert "Perturb LHipRoll + (with LAnkleRoll)" in names
    assert "Perturb RHipRoll + (with RAnkleRoll)" in names  # the mirror


# ------------------------------------------------------------------ stored paths


def test_the_followers_of_a_stored_path_move_with_its_leader() -> None:
    end = {"LHipRoll": 0.05, "LAnkleRoll": -0.05, "RHipRoll": 0.05, "RAnkleRoll": -0.05}
    path = follower_path(
        [{"LHipRoll": 0.0}, {"LHipRoll": 0.05}, {"LKneePitch": 0.7}],
        SWAY,
        end,
        limits(RAnkleRoll=(-0.77, 0.0)),
    )
    assert path[0] == pytest.approx(
        {"LHipRoll": 0.0, "LAnkleRoll": 0.0, "RHipRoll": 0.0, "RAnkleRoll": 0.0}
    )
    assert path[1] == pytest.approx(end)
    assert path[2] == {"LKneePitch": 0.7}  # no leader: nothing follows


def test_a_stored_solution_keeps_its_couplings_and_a_reachable_posture() -> None:
    d = FakeDriver(polls_per_move=0)
    spec = dataclasses.replace(roll_spec(joints=("LHipRoll",)), coupled=SWAY)
    state = start_search(d, spec)
    state.base_q = {"LHipRoll": 0.05}
    state.base_points = [{"LHipRoll": 0.0}, {"LHipRoll": 0.05}]
    # the last command was a rejected trial at 0.08, its followers coupled to it
    trial = {"LHipRoll": 0.08, "LAnkleRoll": -0.08, "RHipRoll": 0.08, "RAnkleRoll": -0.08}
    py_trees.blackboard.Blackboard.set(absolute_key(KEY_COMMANDED), trial)
    store = TrajectoryStore()
    leaf = StoreSolution(spec.name)
    leaf.setup(driver=d, store=store)
    assert tick_statuses(leaf, 2) == [Status.SUCCESS], bb("abort")
    sol = store.get(spec.name)
    assert sol.coupled == SWAY
    assert sol.posture == pytest.approx(
        {"LHipRoll": 0.05, "LAnkleRoll": -0.05, "RHipRoll": 0.05, "RAnkleRoll": -0.05}
    )
    assert StoredSolution.from_dict(sol.to_dict()).coupled == SWAY
