"""Parameters measured as a transition starts (``measure: ..., at: NAME``).

A composed task's later part starts from where the earlier part left the
robot; its targets must come from a measurement taken there, not at the
start of the run.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from fakes import (
    FakeDriver,
    FakeSensor,
    bb,
    resolve_text,
    roll_model,
    roll_plan,
    roll_spec,
    tick_statuses,
)
from py_trees.common import Status

from proprio.behaviours.builder import build_root
from proprio.behaviours.objective import SetObjective
from proprio.behaviours.parameters import MeasureParameters
from proprio.behaviours.run import InitRun
from proprio.behaviours.store import StoredSolution, TrajectoryStore
from proprio.drivers.nao_joints import NAO_JOINT_LIMITS, NAO_POSTURES
from proprio.sensing.measurement import TagNotSeenError
from proprio.sensing.rig import default_rig
from proprio.tasks.errors import TaskError
from proprio.tasks.loader import (
    deferred_measurements,
    load_task,
    measured_key,
    required_measurements,
    resolve,
)
from proprio.tasks.plan import Plan

TASK = """\
name: two_parts
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
  cw: {measure: half_foot_spacing, at: second, nominal: 0.056}
  CW: 2*cw
sequence:
  - transition:
      name: first
      base: right
      joints: [LHipRoll]
      cop: [0, w]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
  - transition:
      name: second
      base: right
      joints: [LHipRoll]
      cop: [0, cw]
      feet: {left: [0, CW, 0], right: [0, 0, 0]}
  - transition:
      name: third
      base: right
      joints: [LHipRoll]
      cop: [0.005, cw]
      feet: {left: [0, CW, 0], right: [0, 0, 0]}
"""


def _resolve(path: Path, measured: dict[str, float] | None = None) -> Plan:
    return resolve(
        load_task(path),
        measured=measured,
        joint_names=tuple(NAO_JOINT_LIMITS),
        rig=default_rig(),
        postures=NAO_POSTURES,
    )


def _write(tmp_path: Path, text: str = TASK) -> Path:
    path = tmp_path / "task.yaml"
    path.write_text(text)
    return path


# ------------------------------------------------------------------ the loader


def test_a_parameter_measured_at_a_transition_is_not_measured_at_start(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path))
    assert required_measurements(task) == {"half_foot_spacing"}
    assert deferred_measurements(task) == {"second": {"half_foot_spacing"}}
    assert _resolve(_write(tmp_path)).measure_at == {"second": ("half_foot_spacing",)}


def test_values_measured_at_the_transition_give_its_targets(tmp_path: Path) -> None:
    path = _write(tmp_path)
    start = {"half_foot_spacing": 0.05}
    before = _resolve(path, start)
    assert before.transitions[1].objective.cop_target_m == pytest.approx((0.0, 0.056))
    after = _resolve(path, {**start, measured_key("foot_spacing", "second"): 0.13})
    first, second, third = after.transitions
    assert first.objective.cop_target_m == pytest.approx((0.0, 0.05))  # start value kept
    assert second.objective.cop_target_m == pytest.approx((0.0, 0.065))
    assert third.objective.feet_targets["left"][1] == pytest.approx(0.13)
    assert measured_key("foot_spacing", "second") == "foot_spacing@second"


def test_an_unknown_transition_is_an_error_naming_the_path(tmp_path: Path) -> None:
    with pytest.raises(TaskError) as info:
        resolve_text(tmp_path, TASK.replace("at: second", "at: secnd"))
    message = str(info.value)
    assert "parameters.cw.at" in message and "'secnd'" in message
    assert "not in the plan" in message and "did you mean 'second'" in message


def test_an_earlier_transition_may_not_use_the_parameter(tmp_path: Path) -> None:
    """It would run with the nominal value: refused before anything moves."""
    text = TASK.replace("      cop: [0, w]\n", "      cop: [0, cw]\n", 1)
    with pytest.raises(TaskError) as info:
        resolve_text(tmp_path, text)
    message = str(info.value)
    assert "parameters.cw.at" in message
    assert "earlier transition 'first' uses it" in message


def test_the_shipped_calibration_measures_its_stance_at_cal_start() -> None:
    plan = _resolve(Path("tasks/walk_and_calibrate.yaml"))
    assert plan.measure_at == {"cal_start": ("half_foot_spacing",)}
    assert "half_foot_spacing" in required_measurements(
        load_task(Path("tasks/walk_and_calibrate.yaml"))
    )  # the walk's own w


# ---------------------------------------------------------------- the leaf


def _leaf_with(driver: FakeDriver, sensor: FakeSensor, replan) -> MeasureParameters:  # noqa: ANN001
    InitRun().tick_once()
    leaf = MeasureParameters("second", ("half_foot_spacing",))
    leaf.expect(roll_plan(roll_spec("first"), roll_spec("second")).transitions)
    leaf.setup(driver=driver, sensor=sensor, replan=replan)
    return leaf


def test_the_leaf_measures_replans_and_set_objective_takes_the_new_spec() -> None:
    driver = FakeDriver()
    sensor = FakeSensor(driver, roll_model())  # left foot at y = 0.1 m
    asked: list[dict[str, float]] = []
    new_second = roll_spec("second", cop_target=(0.0, 0.05))

    def replan(measured):  # noqa: ANN001, ANN202
        asked.append(dict(measured))
        return roll_plan(roll_spec("first"), new_second)

    leaf = _leaf_with(driver, sensor, replan)
    assert tick_statuses(leaf, 3) == [Status.SUCCESS]
    assert asked == [
        {"half_foot_spacing@second": pytest.approx(0.05), "foot_spacing@second": pytest.approx(0.1)}
    ]
    assert bb("replanned")["second"] == new_second
    setter = SetObjective(roll_spec("second"))  # built with the nominal spec
    setter.setup(driver=driver)
    setter.tick_once()
    assert setter.status == Status.SUCCESS
    assert bb("search").spec.objective.cop_target_m == (0.0, 0.05)


def test_a_target_invalid_with_the_new_values_stops_the_run() -> None:
    driver = FakeDriver()

    def replan(measured):  # noqa: ANN001, ANN202
        raise TaskError(
            "the CoP target lies outside the support polygon",
            file="task.yaml",
            path=("sequence", 1, "transition", "cop"),
        )

    leaf = _leaf_with(driver, FakeSensor(driver, roll_model()), replan)
    assert tick_statuses(leaf, 3) == [Status.FAILURE]
    abort = bb("abort")
    assert abort.kind == "parameters" and abort.transition == "second"
    assert "support polygon" in abort.reason
    assert driver.commands == []  # nothing moved
    assert bb("replanned") == {}


def test_a_replan_that_changes_the_searched_joints_is_refused() -> None:
    driver = FakeDriver()
    other = roll_spec("second", joints=("LHipRoll", "RHipRoll"))
    leaf = _leaf_with(
        driver,
        FakeSensor(driver, roll_model()),
        lambda measured: roll_plan(roll_spec("first"), other),
    )
    assert tick_statuses(leaf, 3) == [Status.FAILURE]
    assert "only targets may depend" in bb("abort").reason


def test_a_failed_measurement_stops_the_run() -> None:
    driver = FakeDriver()
    sensor = FakeSensor(driver, roll_model())
    sensor.raise_on_measure = TagNotSeenError("left", 1, (0, 2))
    leaf = _leaf_with(driver, sensor, lambda measured: pytest.fail("replanned"))
    assert tick_statuses(leaf, 3) == [Status.FAILURE]
    assert bb("abort").kind == "parameters" and "left tag" in bb("abort").reason


# ------------------------------------------------------------------ the builder


def _measuring_plan() -> Plan:
    plan = roll_plan(roll_spec("first"), roll_spec("second"), roll_spec("third"))
    return replace(plan, measure_at={"second": ("half_foot_spacing",)})


def test_the_builder_puts_the_leaf_before_its_transition() -> None:
    names = [c.name for c in build_root(_measuring_plan()).children]
    assert names[names.index("second") - 1] == "Measure half_foot_spacing at second"
    assert names.index("first") < names.index("second")


def test_a_resume_past_the_transition_does_not_measure_again() -> None:
    plan = _measuring_plan()
    store = TrajectoryStore.from_solutions(
        StoredSolution(
            name=n, joints=("LHipRoll",), final={"LHipRoll": 0.0}, posture={"LHipRoll": 0.0}
        )
        for n in ("first", "second")
    )
    names = [c.name for c in build_root(plan, resume=store).children]
    assert not any(n.startswith("Measure half_foot_spacing") for n in names)
