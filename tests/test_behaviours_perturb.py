"""Perturb: probe moves, tick by tick, with the scripted FakeDriver."""

from __future__ import annotations

import pytest
from fakes import (
    NAO_LEG_LIMITS,
    FakeDriver,
    bb,
    roll_spec,
    start_search,
    tick_statuses,
)
from py_trees.common import Status

from proprio.behaviours.perturb import Perturb
from proprio.contracts import Driver, JointLimitError

R, F, S = Status.RUNNING, Status.FAILURE, Status.SUCCESS


def perturb(driver: FakeDriver, joint: str, sign: int) -> Perturb:
    leaf = Perturb(joint, sign)
    leaf.setup(driver=driver)
    return leaf


def assert_within_limits(driver: FakeDriver) -> None:
    for cmd in driver.commands:
        for j, v in cmd.items():
            lo, hi = NAO_LEG_LIMITS[j]
            assert lo <= v <= hi, f"{j} = {v} commanded outside [{lo}, {hi}]"


def test_fake_driver_satisfies_the_protocol():
    assert isinstance(FakeDriver(), Driver)


def test_probe_runs_while_moving_then_succeeds():
    d = FakeDriver(polls_per_move=2)
    start_search(d, roll_spec(perturbation_rad=0.02))
    leaf = perturb(d, "RHipRoll", -1)
    assert tick_statuses(leaf, 10) == [R, R, S]
    assert d.commands == [
        {"LHipRoll": 0.0, "RHipRoll": -0.02, "LAnkleRoll": 0.0, "RAnkleRoll": 0.0}
    ]
    pending = bb("search").pending
    assert (pending.joint, pending.sign, pending.delta_rad) == (
        "RHipRoll",
        -1,
        pytest.approx(-0.02),
    )
    assert bb("commanded")["RHipRoll"] == pytest.approx(-0.02)


def test_zero_poll_move_succeeds_on_the_first_tick():
    d = FakeDriver(polls_per_move=0)
    start_search(d, roll_spec())
    assert tick_statuses(perturb(d, "LHipRoll", 1), 5) == [S]


def test_fall_fails_with_the_reason_on_the_blackboard():
    d = FakeDriver(move_script=[(1, "fallen")])
    start_search(d, roll_spec())
    assert tick_statuses(perturb(d, "LHipRoll", 1), 10) == [R, F]
    abort = bb("abort")
    assert abort.kind == "fallen" and abort.transition == "a->b" and "LHipRoll" in abort.leaf


def test_settle_timeout_is_recorded_and_tolerated():
    d = FakeDriver(move_script=[(1, "timeout")])
    start_search(d, roll_spec())
    assert tick_statuses(perturb(d, "LHipRoll", 1), 10) == [R, S]
    assert bb("search").timeouts[0]["reason"] == "timeout"


def test_offset_is_bounded_by_the_step_bound():
    d = FakeDriver(polls_per_move=0)
    start_search(d, roll_spec(perturbation_rad=0.05, max_step_rad=0.01))
    perturb(d, "LAnkleRoll", 1).tick_once()
    assert d.commands[-1]["LAnkleRoll"] == pytest.approx(0.01)


def test_offset_is_clipped_at_a_joint_limit():
    hi = NAO_LEG_LIMITS["RHipRoll"][1]
    d = FakeDriver(polls_per_move=0, initial={"RHipRoll": hi - 0.005})
    start_search(d, roll_spec(perturbation_rad=0.02))
    perturb(d, "RHipRoll", 1).tick_once()
    assert d.commands[-1]["RHipRoll"] == pytest.approx(hi)
    state = bb("search")
    assert state.pending.delta_rad == pytest.approx(0.005)
    assert state.clamped[0]["joint"] == "RHipRoll"
    assert_within_limits(d)


def test_at_the_limit_the_probe_is_one_sided_and_nothing_moves():
    lo = NAO_LEG_LIMITS["LHipRoll"][0]
    d = FakeDriver(initial={"LHipRoll": lo})
    start_search(d, roll_spec())
    leaf = perturb(d, "LHipRoll", -1)
    assert tick_statuses(leaf, 5) == [S]
    assert d.commands == []
    state = bb("search")
    assert state.pending.reuse_base and state.pending.delta_rad == 0.0
    assert state.one_sided == [{"update": 0, "joint": "LHipRoll", "side": "-"}]
    perturb(d, "LHipRoll", 1).tick_once()  # the other side still probes
    assert d.commands[-1]["LHipRoll"] == pytest.approx(lo + 0.02)


def test_interrupt_cancels_the_move():
    d = FakeDriver(polls_per_move=5)
    start_search(d, roll_spec())
    leaf = perturb(d, "LHipRoll", 1)
    assert tick_statuses(leaf, 2) == [R, R]
    leaf.stop(Status.INVALID)
    assert d.moves[-1].cancelled


def test_finished_probe_is_not_cancelled_when_reset():
    d = FakeDriver(polls_per_move=0)
    start_search(d, roll_spec())
    leaf = perturb(d, "LHipRoll", 1)
    leaf.tick_once()
    leaf.stop(Status.INVALID)  # what a Sequence does to finished children on restart
    assert not d.moves[-1].cancelled


def test_refused_target_fails(monkeypatch):
    d = FakeDriver()
    start_search(d, roll_spec())

    def refuse(*a, **kw):
        raise JointLimitError("LHipRoll refused")

    monkeypatch.setattr(d, "begin_move", refuse)
    assert tick_statuses(perturb(d, "LHipRoll", 1), 3) == [F]
    assert bb("abort").kind == "joint_limit"


def test_move_that_never_reports_trips_the_driver_time_watchdog():
    d = FakeDriver(move_script=[(10_000, "settled")], poll_dt_s=0.1)
    start_search(d, roll_spec())
    statuses = tick_statuses(perturb(d, "LHipRoll", 1), 500)
    assert statuses[-1] == F and len(statuses) < 200
    assert bb("abort").kind == "watchdog"
    assert d.moves[-1].cancelled


def test_bad_sign_is_rejected():
    with pytest.raises(ValueError):
        Perturb("LHipRoll", 0)
