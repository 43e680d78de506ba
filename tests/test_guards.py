"""Contact guards: a loaded free foot does not start a slide, a contact change is not fitted."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import py_trees
import pytest
from fakes import (
    HALF_WEIGHT_N,
    ROLL_JOINTS,
    FakeDriver,
    FakeSensor,
    bb,
    make_measurement,
    roll_model,
    roll_plan,
    roll_spec,
    start_search,
    tick_statuses,
)
from py_trees.common import Status

from proprio.behaviours import PlanBuildError, TrajectoryStore, build_tree, run_until_done
from proprio.behaviours.blackboard import Probe
from proprio.behaviours.builder import step_leaves
from proprio.behaviours.cost import evaluate
from proprio.behaviours.guards import (
    EntryWithin,
    FreeFootUnloaded,
    LeaveOutProbes,
    contact_change,
    shoe_moved_mm,
)
from proprio.tasks.optimizers import optimizer_settings
from proprio.tasks.plan import ConvergenceSpec, GuardSpec, RetrySpec

WEIGHT_N = 2 * HALF_WEIGHT_N


class RowLog:
    def __init__(self):
        self.rows = []

    def write(self, row):
        self.rows.append(dict(row))


class LoadingSensor(FakeSensor):
    """The roll model; the free (left) shoe carries 5 % of the weight, or 40 % where
    ``loads(q)`` says so (the foot caught the floor again)."""

    def __init__(self, driver, loads):
        super().__init__(driver, roll_model())
        self.loads = loads

    def measure(self, base_side):
        left = 0.4 if self.loads(self.driver.q) else 0.05
        self.grf_side_n = {"left": WEIGHT_N * left, "right": WEIGHT_N * (1.0 - left)}
        return super().measure(base_side)


def moved(q, n=1):
    """More than ``n`` joints away from 0."""
    return sum(abs(v) > 1e-9 for v in q.values()) > n


def guarded(spec=None, **guards):
    spec = spec or roll_spec("a->b")
    return replace(
        spec,
        optimizer=optimizer_settings(kind="trust_region", max_trials=3, forced_steps=1),
        guards=GuardSpec(**guards),
    )


def again(label="search on from here"):
    return RetrySpec(
        label=label,
        convergence=ConvergenceSpec(cost_threshold=1e-3, min_improvement=1e-6, max_updates=30),
    )


def run(plan, driver, sensor, log=None):
    store = TrajectoryStore()
    tree = build_tree(plan)
    tree.setup(driver=driver, sensor=sensor, store=store, logger=log)
    return run_until_done(tree, max_ticks=50_000), store


# --- the start guard ------------------------------------------------------------


def test_a_loaded_free_foot_does_not_start_the_search():
    d = FakeDriver(polls_per_move=1)
    spec = replace(
        roll_spec("a->b", on_miss="stop"),
        guards=GuardSpec(start_free_load_max=0.1),
        retries=(again(),),
    )
    status, store = run(roll_plan(spec), d, FakeSensor(d, roll_model()))  # half the weight each
    assert status == Status.FAILURE and d.commands == []  # nothing moved
    abort = bb("abort")
    assert abort.kind == "goals_missed" and "free foot loaded" in abort.reason
    (result,) = store.results()
    assert [(a.reason, a.searches, a.updates) for a in result.attempts] == [
        ("free foot loaded", 1, 0),
        ("free foot loaded", 1, 0),
    ]
    assert result.misses == ("free foot loaded: the left foot carries 0.50 of the weight > 0.1",)


def test_an_unloaded_free_foot_starts_the_search():
    d = FakeDriver(polls_per_move=1)
    spec = replace(roll_spec("a->b", on_miss="stop"), guards=GuardSpec(start_free_load_max=0.1))
    status, store = run(roll_plan(spec), d, LoadingSensor(d, lambda q: False))
    assert status == Status.SUCCESS and store.results()[0].met


def test_the_start_guard_leaf_reads_the_attempts_first_base_point():
    d = FakeDriver(polls_per_move=0)
    spec = roll_spec("a->b")
    for left, expected in [(0.05, Status.SUCCESS), (0.11, Status.FAILURE)]:
        state = start_search(d, spec)
        m = make_measurement(grf_side_n={"left": WEIGHT_N * left, "right": WEIGHT_N * (1 - left)})
        state.record_base(1.0, m)
        assert tick_statuses(FreeFootUnloaded(0.1), 1) == [expected]
        assert bb("abort") is None
    (record,) = bb("search").attempts
    assert record.reason == "free foot loaded" and record.retryable


# --- the entry guard ------------------------------------------------------------


def test_a_stance_off_the_previous_goals_is_not_searched_from():
    d = FakeDriver(polls_per_move=1)
    broken = roll_spec("a->b", max_updates=1, on_miss="continue")  # ends 26 mm off
    after = replace(roll_spec("b->c", on_miss="stop"), max_entry_error_mm=5.0, retries=(again(),))
    status, store = run(roll_plan(broken, after), d, FakeSensor(d, roll_model()))
    assert status == Status.FAILURE
    a, b = store.results()
    assert not a.met
    # one attempt, no search: a retry cannot repair the stance it starts from
    (record,) = b.attempts
    assert (record.reason, record.searches, record.retryable) == ("entry off", 0, False)
    assert record.misses[0].startswith("entry off: the stance is ")
    assert record.misses[0].endswith("mm off a->b's goals > 5")
    assert "entry off" in bb("abort").reason


def test_the_entry_guard_passes_within_its_bound_and_where_the_entry_is_unknown():
    d = FakeDriver(polls_per_move=0)
    state = start_search(d, roll_spec("a->b"))
    assert state.entry_error_mm is None  # the first transition: nothing before it
    assert tick_statuses(EntryWithin(5.0), 1) == [Status.SUCCESS]
    state.entry_error_mm, state.entry_of = 4.9, "before"
    assert tick_statuses(EntryWithin(5.0), 1) == [Status.SUCCESS]
    state.entry_error_mm = 5.1
    assert tick_statuses(EntryWithin(5.0), 1) == [Status.FAILURE]
    assert not bb("search").attempts[-1].retryable


# --- rejected trials ------------------------------------------------------------


def prepared(spec, driver, sensor):
    """A search state at q = 0 with a base measurement and forward probes (one joint each)."""
    state = start_search(driver, spec)
    m = sensor.measure("right")
    state.record_base(evaluate(m, spec.objective).cost, m)
    probes = []
    for i, j in enumerate(ROLL_JOINTS):
        q = dict.fromkeys(ROLL_JOINTS, 0.0)
        q[j] = 0.02
        driver.q.update(q)
        pm = sensor.measure("right")
        b = evaluate(pm, spec.objective)
        probes.append(Probe("probe", j, 1, 0.02, q, b.cost, b.residual, i + 2, pm))
        driver.q.update(dict.fromkeys(ROLL_JOINTS, 0.0))
    state.probes = probes
    return state


def one_update(spec, d, sensor, log):
    state = prepared(spec, d, sensor)
    seq = py_trees.composites.Sequence(name="step", memory=True, children=step_leaves(spec))
    for node in seq.iterate():
        node.setup(driver=d, sensor=sensor, logger=log)
    assert tick_statuses(seq, 30)[-1] == Status.SUCCESS
    return state.history[0]


def test_a_trial_that_loads_the_free_foot_is_rejected_the_radius_shrinks_and_it_is_not_fitted():
    d = FakeDriver(polls_per_move=0)
    sensor = LoadingSensor(d, moved)  # a probe moves one joint; every trial loads the foot
    spec = guarded(free_load_max=0.2)
    log = RowLog()
    f0 = one_update(spec, d, sensor, log)
    rows = log.rows
    assert [r["accepted"] for r in rows] == [False] * 3
    assert all(r["rejected"].startswith("the free (left) foot loaded again: 0.40") for r in rows)
    # each trial half the length of the one before (the trust region shrank)
    sizes = [max(abs(v) for v in r["q_commanded"].values()) for r in rows]
    assert sizes[1] == pytest.approx(sizes[0] / 2) and sizes[2] == pytest.approx(sizes[1] / 2)
    own = bb("optimizer").own
    assert len(own.points) == 1 + len(ROLL_JOINTS)  # the base point and the probes, no trial
    assert own.forced == 0  # a contact change is never forced
    state = bb("search")
    assert state.history == [f0, f0] and d.commands[-1] == dict.fromkeys(ROLL_JOINTS, 0.0)
    assert [r["kind"] for r in state.rejected] == ["trial"] * 3


def test_without_the_guard_the_loading_trial_is_taken():
    d = FakeDriver(polls_per_move=0)
    sensor = LoadingSensor(d, moved)
    spec = guarded()  # no guard
    log = RowLog()
    f0 = one_update(spec, d, sensor, log)
    assert [r["accepted"] for r in log.rows] == [True]
    state = bb("search")
    assert state.history[-1] < f0 and state.rejected == []


def test_a_whole_guarded_search_never_takes_a_point_that_loads_the_free_foot():
    def loads(q):  # the left foot catches the floor past a roll of the left hip
        return q["LHipRoll"] < -0.03

    outcomes = {}
    for guards in ({}, {"free_load_max": 0.2}):
        d = FakeDriver(polls_per_move=1)
        log = RowLog()
        spec = guarded(roll_spec("a->b", max_updates=30), **guards)
        status, _ = run(roll_plan(spec), d, LoadingSensor(d, loads), log)
        assert status == Status.SUCCESS
        taken = [r for r in log.rows if r["kind"] == "base" or r.get("accepted")]
        outcomes[bool(guards)] = (
            max(r["measurement"]["grf_side_n"]["left"] / WEIGHT_N for r in taken),
            sum("rejected" in r for r in log.rows),
        )
    assert outcomes[False][0] == pytest.approx(0.4)  # unguarded: it walked into the contact
    assert outcomes[True][0] == pytest.approx(0.05) and outcomes[True][1] > 0


# --- probes left out ------------------------------------------------------------


def test_probes_that_change_the_contact_are_left_out_of_the_model():
    d = FakeDriver(polls_per_move=0)
    sensor = LoadingSensor(d, lambda q: q["LHipRoll"] > 0.01)
    spec = guarded(free_load_max=0.2)
    prepared(spec, d, sensor)
    assert tick_statuses(LeaveOutProbes(), 1) == [Status.SUCCESS]
    state = bb("search")
    assert [p.joint for p in state.probes] == list(ROLL_JOINTS[1:])
    (rejected,) = state.rejected
    assert rejected["kind"] == "probe" and rejected["joint"] == "LHipRoll"
    assert state.attempts == []


def test_an_attempt_whose_every_probe_changes_the_contact_misses():
    d = FakeDriver(polls_per_move=0)
    sensor = LoadingSensor(d, lambda q: moved(q, 0))
    prepared(guarded(free_load_max=0.2), d, sensor)
    assert tick_statuses(LeaveOutProbes(), 1) == [Status.FAILURE]
    state = bb("search")
    assert state.probes == [] and len(state.rejected) == len(ROLL_JOINTS)
    (record,) = state.attempts
    assert record.reason == "contact changed at every probe" and bb("abort") is None


def test_the_tree_draws_the_guards():
    from proprio.behaviours import ascii_tree

    spec = replace(guarded(free_load_max=0.2), guards=GuardSpec(0.1, 0.2), max_entry_error_mm=8.0)
    text = ascii_tree(build_tree(roll_plan(spec)))
    for name in [
        "Entry within 8 mm?", "Free foot unloaded (at most 0.1)?",
        "Leave out probes that changed the contact", "judge unless the contact changed",
        "Reject if the contact changed",
    ]:  # fmt: skip
        assert name in text, text
    assert "Reject if the contact changed" not in ascii_tree(build_tree(roll_plan(guarded())))


@pytest.mark.parametrize(
    "guard", ["free_load_max", "min_plate_gap_mm", "support_slip_max_mm", "free_slip_max_mm"]
)
def test_guards_that_reject_trials_need_the_trust_region(guard):
    spec = replace(roll_spec("a->b"), guards=GuardSpec(**{guard: 0.2}))
    with pytest.raises(PlanBuildError, match="trust_region"):
        build_tree(roll_plan(spec))


# --- what changes the contact ---------------------------------------------------


def feet_at(left_xy=(0.0, 0.1), right_xy=(0.0, 0.0), gap_m=None):
    m = make_measurement()
    world = {}
    for side, (x, y) in (("left", left_xy), ("right", right_xy)):
        pose = np.eye(4)
        pose[:2, 3] = (x, y)
        world[side] = pose
    return replace(m, feet_world=world, shoe_gap_m=gap_m)


def test_the_support_foot_slipping_beyond_its_bound_changes_the_contact():
    spec = replace(roll_spec("a->b"), guards=GuardSpec(support_slip_max_mm=2.0))
    start = feet_at()
    assert shoe_moved_mm(start, feet_at(right_xy=(0.003, 0.004)), "right") == pytest.approx(5.0)
    assert contact_change(spec, start, feet_at(right_xy=(0.001, 0.0)), start) is None
    why = contact_change(spec, start, feet_at(right_xy=(0.003, 0.0)), start)
    assert why == "the support (right) foot slipped 3.0 mm > 2"
    # the free foot may move as it likes
    assert contact_change(spec, start, feet_at(left_xy=(0.03, 0.1)), start) is None


def test_the_free_foot_slipping_from_the_base_point_changes_the_contact():
    """``free_slip_max_mm`` is judged against the base point, not the attempt's start."""
    spec = replace(roll_spec("a->b"), guards=GuardSpec(free_slip_max_mm=2.0))
    start, base = feet_at(), feet_at(left_xy=(0.0, 0.095))  # it has crept 5 mm since the start
    assert contact_change(spec, base, feet_at(left_xy=(0.0, 0.094)), start) is None
    why = contact_change(spec, base, feet_at(left_xy=(0.0, 0.092)), start)
    assert why == "the free (left) foot slipped 3.0 mm > 2"
    # the support foot is not this guard's
    assert (
        contact_change(spec, base, feet_at(left_xy=(0.0, 0.095), right_xy=(0.01, 0)), start) is None
    )


def test_plates_closing_in_changes_the_contact_only_where_the_gap_is_measured():
    spec = replace(roll_spec("a->b"), guards=GuardSpec(min_plate_gap_mm=4.0))
    apart, close = feet_at(gap_m=0.006), feet_at(gap_m=0.002)
    assert contact_change(spec, apart, close, apart) == "the shoe plates 2.0 mm apart < 4"
    assert contact_change(spec, apart, feet_at(gap_m=None), apart) is None
    assert contact_change(spec, close, feet_at(gap_m=0.001), close) is None  # already close
    assert contact_change(spec, apart, apart, apart) is None
