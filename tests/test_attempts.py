"""Attempts: a missed transition is retried by the tree's fallbacks, then stops or goes on."""

from __future__ import annotations

import io
from dataclasses import replace

import numpy as np
import py_trees
import pytest
from fakes import (
    ROLL_JOINTS,
    FakeDriver,
    FakeSensor,
    bb,
    roll_model,
    roll_plan,
    roll_spec,
    start_search,
    tick_statuses,
)
from py_trees.common import Status

from proprio.behaviours import TrajectoryStore, ascii_tree, build_tree, run_until_done
from proprio.behaviours.attempts import (
    GoalsMet,
    MoveToEntry,
    RetryAllowed,
    entry_waypoints,
)
from proprio.behaviours.blackboard import AbortInfo, AttemptRecord, TransitionResult
from proprio.behaviours.builder import resume_skip
from proprio.behaviours.cost import evaluate
from proprio.tasks.optimizers import optimizer_settings
from proprio.tasks.plan import ConvergenceSpec, RetrySpec


class RowLog:
    def __init__(self):
        self.rows = []

    def write(self, row):
        self.rows.append(dict(row))


def again(label="search on from here", restart="here", max_updates=30, **kw) -> RetrySpec:
    """A retry that may reach roll_spec's goals (its default budget)."""
    convergence = ConvergenceSpec(
        cost_threshold=1e-3, min_improvement=1e-6, max_updates=max_updates
    )
    return RetrySpec(label=label, restart=restart, convergence=convergence, **kw)


def tr(spec):
    return replace(spec, optimizer=optimizer_settings(kind="trust_region"))


def run(plan, *, driver=None, sensor=None, store=None, log=None, post_tick=None):
    d = driver or FakeDriver(polls_per_move=1)
    s = sensor or FakeSensor(d, roll_model())
    store = store if store is not None else TrajectoryStore()
    tree = build_tree(plan)
    tree.setup(driver=d, sensor=s, store=store, logger=log)
    status = run_until_done(tree, max_ticks=50_000, post_tick=post_tick)
    return status, d, store, tree


#: one update cannot reach the goals: the first attempt misses
SHORT = {"max_updates": 1, "on_miss": "stop"}


# --- the attempts --------------------------------------------------------------


def test_a_miss_is_retried_and_the_retry_that_meets_is_the_result():
    spec = replace(tr(roll_spec("a->b", **SHORT)), retries=(again(),))
    log = RowLog()
    status, d, store, _ = run(roll_plan(spec), log=log)
    assert status == Status.SUCCESS
    (result,) = store.results()
    assert [a.met for a in result.attempts] == [False, True]
    assert result.met and result.misses == ()
    first, second = result.attempts
    assert first.reason == "max_updates" and first.updates == 1 and first.misses
    assert (second.label, second.restart) == ("search on from here", "here")
    assert result.searches == first.searches + second.searches == len(log.rows)
    assert result.updates == first.updates + second.updates
    # the searches count on across the attempts; the retry probes afresh (cold)
    assert [r["search"] for r in log.rows] == list(range(1, len(log.rows) + 1))
    # the log says which attempt a search is of, and numbers the updates on across them
    assert [r.get("attempt", 1) for r in log.rows] == [1] * first.searches + [2] * second.searches
    updates = [r["update"] for r in log.rows]
    assert updates == sorted(updates) and updates[-1] == result.updates - 1  # its last trial
    retry_rows = log.rows[first.searches :]
    assert [r["kind"] for r in retry_rows[: 1 + len(ROLL_JOINTS)]] == ["base"] + ["probe"] * 4
    # searched on from where the first attempt ended, and stored as one path
    solution = store.get("a->b")
    assert solution.final == bb("search").base_q
    assert solution.trajectory[0] == dict.fromkeys(ROLL_JOINTS, 0.0)  # where attempt 1 began
    assert len(solution.trajectory) == first.updates + 1 + len(bb("search").base_points)


def test_a_retry_with_its_own_couplings_moves_each_follower_with_its_leader():
    # the first attempt searches the four rolls; the retry two, the others following
    coupled = (("RHipRoll", "LHipRoll", 1.0), ("RAnkleRoll", "LAnkleRoll", 1.0))
    retry = again("the ankles apart", joints=("LHipRoll", "LAnkleRoll"), coupled=coupled)
    spec = replace(tr(roll_spec("a->b", cop_target=(0.0, -0.02), **SHORT)), retries=(retry,))
    log = RowLog()
    status, d, store, _ = run(roll_plan(spec), log=log)
    (result,) = store.results()
    assert status == Status.SUCCESS and [a.met for a in result.attempts] == [False, True]
    first = result.attempts[0].searches
    probes = [r for r in log.rows[first:] if r["kind"] == "probe"]
    # the retry probes its two joints only ...
    assert {r["joint"] for r in probes} == {"LHipRoll", "LAnkleRoll"}
    # ... and every posture it commands keeps each follower's offset from its
    # leader (ratio 1), where the first attempt moved the four rolls apart
    retry_moves = len(probes) + sum(r["kind"] == "trial" for r in log.rows[first:])
    offsets = {
        (round(q["RHipRoll"] - q["LHipRoll"], 9), round(q["RAnkleRoll"] - q["LAnkleRoll"], 9))
        for q in d.commands[-retry_moves:]
    }
    assert len(offsets) == 1
    assert len({(q["RHipRoll"] - q["LHipRoll"]) for q in d.commands[:-retry_moves]}) > 1


def test_every_attempt_missed_stops_the_run_naming_the_transition_and_the_goal():
    first = replace(roll_spec("a->b", **SHORT), retries=(again(max_updates=1),))
    never = roll_spec("b->c")
    status, d, store, _ = run(roll_plan(first, never))
    assert status == Status.FAILURE
    abort = bb("abort")
    assert abort.kind == "goals_missed" and abort.transition == "a->b"
    assert abort.reason.startswith("a->b missed its goals in 2 attempts: CoP ")
    assert "search on from here" in abort.reason and "max_updates" in abort.reason
    # the missed transition is stored (its attempts reported), the next one never ran
    (result,) = store.results()
    assert result.name == "a->b" and not result.met and len(result.attempts) == 2
    assert "b->c" not in store
    # --resume searches it again rather than going on after it
    assert resume_skip(roll_plan(first, never), store) == 0


def test_on_miss_continue_goes_on_after_the_last_attempt():
    first = replace(
        roll_spec("a->b", max_updates=1, on_miss="continue"), retries=(again(max_updates=1),)
    )
    status, _, store, _ = run(roll_plan(first, roll_spec("b->c")))
    assert status == Status.SUCCESS
    a, b = store.results()
    assert not a.met and len(a.attempts) == 2 and b.met
    assert resume_skip(roll_plan(first, roll_spec("b->c")), store) == 2


def test_a_run_that_meets_at_once_searches_exactly_as_without_retries():
    plain = tr(roll_spec("a->b"))
    with_retries = replace(plain, retries=(again(), again("again", "entry")), on_miss="stop")
    runs = []
    for spec in (plain, with_retries):
        log = RowLog()
        status, d, store, _ = run(roll_plan(spec, roll_spec("b->c")), log=log)
        assert status == Status.SUCCESS
        runs.append(([r["q_commanded"] for r in log.rows], d.commands, store.results()))
    (rows0, cmds0, res0), (rows1, cmds1, res1) = runs
    assert rows0 == rows1 and cmds0 == cmds1
    assert [r.searches for r in res0] == [r.searches for r in res1]
    assert all(len(r.attempts) == 1 and r.attempts[0].met for r in res1)


def test_a_retry_from_the_entry_moves_back_step_bounded_then_searches():
    # a: moves the rolls far (a large step); b: a big first step, then a retry from b's entry
    a = roll_spec("a->b", cop_target=(0.0, -0.02))
    b = replace(
        roll_spec("b->c", cop_target=(0.0, 0.0), step=0.05, **SHORT),
        retries=(again("again from the entry", "entry", max_step_rad=0.02, max_updates=60),),
    )
    status, d, store, tree = run(roll_plan(a, b))
    assert status == Status.SUCCESS
    entry = store.get("a->b").posture
    (move,) = [n for n in tree.root.iterate() if isinstance(n, MoveToEntry)]
    path = move.planned
    start = d.commands[d.commands.index(path[0]) - 1]
    assert len(path) > 2
    for before, after in zip([start, *path], path, strict=False):
        assert max(abs(after[j] - before[j]) for j in entry) <= 0.02 + 1e-12
    assert path[-1] == pytest.approx(entry)
    result = store.get("b->c").result
    assert [(x.restart, x.met) for x in result.attempts] == [("", False), ("entry", True)]
    # the stored path of b->c starts at its entry, not at the missed attempt's detour
    assert store.get("b->c").trajectory[0] == pytest.approx({j: entry[j] for j in ROLL_JOINTS})


@pytest.mark.parametrize(("unloaded", "met"), [("left", True), ("right", False)])
def test_going_back_to_the_entry_needs_only_the_support_foot_loaded(unloaded, met):
    # the entry of a slide: the free (left) foot unloaded; the base is the right foot
    a = roll_spec("a->b", cop_target=(0.0, -0.02))
    b = replace(
        roll_spec("b->c", cop_target=(0.0, 0.0), step=0.05, **SHORT),
        retries=(again("again from the entry", "entry", max_step_rad=0.02, max_updates=60),),
    )
    d = FakeDriver(polls_per_move=1)
    s = FakeSensor(d, roll_model())
    tree = build_tree(roll_plan(a, b))
    tree.setup(driver=d, sensor=s, store=TrajectoryStore(), logger=None)
    (move,) = [n for n in tree.root.iterate() if isinstance(n, MoveToEntry)]

    def unload_when_going_back(_tree):
        if move.status == Status.RUNNING:
            s.grf_side_n = {"left": 26.5, "right": 26.5} | {unloaded: 0.5}

    status = run_until_done(tree, max_ticks=50_000, post_tick=unload_when_going_back)
    assert (status == Status.SUCCESS) is met
    if not met:
        abort = bb("abort")
        assert abort.kind == "support_unloaded" and "support (right) foot" in abort.reason


def test_entry_waypoints_bound_every_joint_and_end_at_the_target():
    points = entry_waypoints({"a": 0.0, "b": 1.0}, {"a": 0.25, "b": 0.9, "c": 2.0}, 0.1)
    assert len(points) == 3
    assert points[0] == pytest.approx({"a": 0.25 / 3, "b": 1.0 - 0.1 / 3, "c": 2.0})
    assert points[-1] == {"a": 0.25, "b": 0.9, "c": 2.0}
    assert entry_waypoints({"a": 0.0}, {"a": 0.0}, 0.1) == [{"a": 0.0}]
    with pytest.raises(ValueError):
        entry_waypoints({}, {}, 0.0)


def test_goals_met_records_the_attempt_and_fails_without_an_abort_on_a_miss():
    d = FakeDriver(polls_per_move=0)
    spec = roll_spec("a->b")
    state = start_search(d, spec)
    m = FakeSensor(d, roll_model()).measure("right")  # at q = 0: 40 mm off the CoP goal
    state.record_base(evaluate(m, spec.objective).cost, m)
    state.reason = "min_improvement"
    leaf = GoalsMet()
    assert tick_statuses(leaf, 1) == [Status.FAILURE]
    (record,) = bb("search").attempts
    assert not record.met and record.reason == "min_improvement"
    assert record.misses == ("CoP 40.0 mm > 5",) and record.cop_error_mm == pytest.approx(40.0)
    assert bb("abort") is None
    # a retry may follow a miss, never a fault
    retry = RetryAllowed()
    assert tick_statuses(retry, 1) == [Status.SUCCESS]
    py_trees.blackboard.Blackboard.set("/proprio/abort", AbortInfo("fallen", "fell", "x"))
    assert tick_statuses(RetryAllowed(), 1) == [Status.FAILURE]


def test_a_fault_in_an_attempt_is_not_retried():
    spec = replace(roll_spec("a->b", **SHORT), retries=(again(),))
    d = FakeDriver(polls_per_move=1, move_script=[(1, "settled")] * 3 + [(1, "fallen")])
    status, d, store, _ = run(roll_plan(spec), driver=d)
    assert status == Status.FAILURE
    assert bb("abort").kind == "fallen" and len(store) == 0
    assert bb("search").attempt == 1


def test_the_tree_draws_the_attempts_and_what_a_miss_does():
    spec = replace(
        roll_spec("a->b", on_miss="stop"),
        retries=(again("the CoP first"), again("again from the entry", "entry")),
    )
    text = ascii_tree(build_tree(roll_plan(spec)))
    order = [
        "attempts of a->b", "attempt 1/3", "SetObjective a->b", "Goals met?",
        "attempt 2/3 (the CoP first)", "Retry?", "Restart a->b (the CoP first)",
        "attempt 3/3 (again from the entry)", "Back to the entry of a->b",
        "Restart a->b (again from the entry)", "After a miss: store it and stop",
        "StoreSolution a->b", "Stop if missed",
    ]  # fmt: skip
    positions = [text.index(name) for name in order]
    assert positions == sorted(positions), text
    assert text.count("until converged") == 3
    go_on = ascii_tree(build_tree(roll_plan(roll_spec("a->b", on_miss="continue"))))
    assert "After a miss: store it and go on" in go_on and "Stop if missed" not in go_on


def test_the_progress_says_each_missed_attempt_and_the_retry_that_met():
    from proprio.runner import _Progress

    spec = replace(tr(roll_spec("a->b", **SHORT)), retries=(again("the CoP first"),))
    out = io.StringIO()
    progress = _Progress(out, 0)
    run(roll_plan(spec), post_tick=progress.tick)
    lines = [line for line in out.getvalue().splitlines() if "attempt" in line]
    assert len(lines) == 2, out.getvalue()
    assert lines[0].startswith("  a->b attempt 1/2: MISSED (CoP ")
    assert lines[0].endswith("mm > 5); ended by max_updates after 6 searches")
    assert lines[1].startswith("  a->b attempt 2/2 (the CoP first): met; ended by ")


def test_results_keep_their_attempts_through_json():
    record = AttemptRecord(
        attempt=2, label="in smaller probes", restart="here", searches=7, updates=2,
        reason="min_improvement", met=False, misses=("CoP 6.1 mm > 5",), initial_cost=1.0,
        final_cost=0.4, cop_error_mm=6.1, foot_error_mm=1.0, load_errors={"left": 0.01},
        rejected=1,
    )  # fmt: skip
    r = TransitionResult(
        name="a", updates=3, searches=9, initial_cost=2.0, final_cost=0.4, converged=True,
        reason="min_improvement", cop_error_mm=6.1, foot_error_mm=1.0, attempts=(record,),
    )  # fmt: skip
    d = r.to_dict()
    assert d["attempts"][0]["label"] == "in smaller probes" and d["attempts"][0]["misses"] == [
        "CoP 6.1 mm > 5"
    ]
    assert TransitionResult.from_dict(d) == r
    assert record.describe(3) == "attempt 2/3 (in smaller probes)"
    # a record without a measurement keeps its NaN costs through JSON as null
    empty = AttemptRecord(1, "", "", 0, 0, "entry off", False)
    assert AttemptRecord.from_dict(empty.to_dict()).initial_cost != 0.0
    assert np.isnan(AttemptRecord.from_dict(empty.to_dict()).final_cost)


def test_a_retry_from_the_entry_of_the_first_transition_goes_back_to_where_the_robot_stood():
    """No start posture: nothing was commanded before the first transition."""
    d = FakeDriver(polls_per_move=1, initial={"LHipRoll": 0.05, "RHipRoll": 0.05})
    spec = replace(
        roll_spec("a->b", **SHORT),
        retries=(again("again from the entry", "entry", max_step_rad=0.05, max_updates=60),),
    )
    status, d, store, tree = run(roll_plan(spec), driver=d)
    assert status == Status.SUCCESS, bb("abort")
    (move,) = [n for n in tree.root.iterate() if isinstance(n, MoveToEntry)]
    assert move.planned[-1] == pytest.approx(
        {"LHipRoll": 0.05, "RHipRoll": 0.05, "LAnkleRoll": 0.0, "RAnkleRoll": 0.0}
    )
    assert [a.met for a in store.get("a->b").result.attempts] == [False, True]
