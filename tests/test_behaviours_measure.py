"""Measure: base and probe measurements, safety failures, counting and logging."""

from __future__ import annotations

import pytest
from fakes import FakeDriver, FakeSensor, bb, roll_model, roll_spec, start_search
from py_trees.common import Status

from proprio.behaviours.cost import cost
from proprio.behaviours.measure import Measure
from proprio.behaviours.perturb import Perturb
from proprio.behaviours.store import SearchLog
from proprio.sensing.measurement import TagNotSeenError, UndefinedCopError


class ListLog:
    def __init__(self):
        self.rows = []

    def write(self, row):
        self.rows.append(dict(row))


def rig(**driver_kw):
    d = FakeDriver(polls_per_move=0, **driver_kw)
    s = FakeSensor(d, roll_model())
    return d, s


def measure(d, s, kind="probe", logger=None) -> Measure:
    leaf = Measure(kind)
    leaf.setup(driver=d, sensor=s, logger=logger)
    return leaf


def test_base_measurement_appends_the_cost_to_the_history():
    d, s = rig(initial={"LHipRoll": 0.1})
    spec = roll_spec()
    start_search(d, spec)
    log = ListLog()
    leaf = measure(d, s, "base", log)
    leaf.tick_once()
    assert leaf.status == Status.SUCCESS
    state = bb("search")
    expected = cost(s.measure("right"), spec.objective)
    assert state.history == [pytest.approx(expected)]
    assert state.base_points == [state.base_q] and state.searches == 1
    row = log.rows[0]
    assert row["kind"] == "base" and row["search"] == 1 and row["transition"] == "a->b"
    assert row["q_commanded"]["LHipRoll"] == pytest.approx(0.1)
    assert row["q_measured"]["LHipRoll"] == pytest.approx(0.1)
    assert row["cost"] == pytest.approx(expected)
    assert row["measurement"]["base_side"] == "right"


def test_probe_measurement_is_labelled_with_the_commanded_probe():
    d, s = rig()
    start_search(d, roll_spec(perturbation_rad=0.02))
    measure(d, s, "base").tick_once()
    p = Perturb("RAnkleRoll", 1)
    p.setup(driver=d)
    p.tick_once()
    leaf = measure(d, s)
    leaf.tick_once()
    state = bb("search")
    (probe,) = state.probes
    assert (probe.joint, probe.sign, probe.delta_rad) == ("RAnkleRoll", 1, pytest.approx(0.02))
    assert probe.search_index == 2 and state.pending is None
    assert probe.cost == pytest.approx(cost(s.measure("right"), roll_spec().objective))


def test_one_sided_probe_reuses_the_base_and_takes_no_search():
    d, s = rig(initial={"LHipRoll": -0.379472})
    start_search(d, roll_spec())
    measure(d, s, "base").tick_once()
    p = Perturb("LHipRoll", -1)
    p.setup(driver=d)
    p.tick_once()
    measure(d, s).tick_once()
    state = bb("search")
    assert state.searches == 1 and s.calls == 1
    assert state.probes[0].cost == state.history[0] and state.probes[0].search_index is None


@pytest.mark.parametrize(
    "script, kind",
    [
        (lambda d, s: setattr(d, "tilt", (0.0, 0.7)), "fallen"),
        (lambda d, s: setattr(s, "grf_side_n", {"left": 53.0, "right": 0.5}), "support_unloaded"),
        (lambda d, s: setattr(s, "cop_undefined", "total load 0.1 N"), "cop_undefined"),
        (
            lambda d, s: setattr(s, "raise_on_measure", UndefinedCopError("no load")),
            "cop_undefined",
        ),
        (lambda d, s: setattr(s, "raise_on_measure", TagNotSeenError("left", 1, (0,))), "sensing"),
    ],
)
def test_unsafe_or_failed_measurement_fails_with_a_reason(script, kind):
    d, s = rig()
    start_search(d, roll_spec())
    script(d, s)
    leaf = measure(d, s, "base")
    leaf.tick_once()
    assert leaf.status == Status.FAILURE
    abort = bb("abort")
    assert abort.kind == kind and abort.leaf == "Measure base" and abort.reason
    assert bb("search").history == [] and bb("search").searches == 0


def test_probe_without_a_commanded_probe_is_a_tree_bug():
    d, s = rig()
    start_search(d, roll_spec())
    with pytest.raises(RuntimeError, match="no probe"):
        measure(d, s).tick_once()


def test_rows_reach_a_real_search_log(tmp_path):
    d, s = rig()
    start_search(d, roll_spec())
    with SearchLog(tmp_path / "s.jsonl") as log:
        measure(d, s, "base", log).tick_once()
    (row,) = SearchLog.read(tmp_path / "s.jsonl")
    assert row["search"] == 1 and len(row["residual"]) == 2 + 6 + 6
