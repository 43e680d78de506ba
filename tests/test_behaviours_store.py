"""TrajectoryStore persistence, atomicity and resume; the search log (behaviours.store)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fakes import make_measurement

import proprio.behaviours.store as store_mod
from proprio.behaviours.blackboard import TransitionResult
from proprio.behaviours.store import (
    TRAJECTORY_FILE,
    SearchLog,
    StoredSolution,
    StoredSolutionMissingError,
    StoreFormatError,
    TrajectoryStore,
    measurement_to_dict,
)


def result(name: str) -> TransitionResult:
    return TransitionResult(
        name=name,
        updates=3,
        searches=28,
        initial_cost=8.0,
        final_cost=1e-4,
        converged=True,
        reason="cost_threshold",
        cop_error_mm=0.1,
        foot_error_mm=None,
        reached_threshold=True,
    )


def solution(name: str, x: float = 0.1) -> StoredSolution:
    return StoredSolution(
        name=name,
        joints=("LHipRoll", "RHipRoll"),
        final={"LHipRoll": x, "RHipRoll": -x},
        posture={"LHipRoll": x, "RHipRoll": -x, "LKneePitch": 0.5},
        trajectory=({"LHipRoll": 0.0, "RHipRoll": 0.0}, {"LHipRoll": x, "RHipRoll": -x}),
        result=result(name),
    )


def test_every_add_persists_and_loads_back(tmp_path):
    store = TrajectoryStore(tmp_path, plan_name="walk")
    store.add(solution("a->b"))
    on_disk = json.loads((tmp_path / TRAJECTORY_FILE).read_text())
    assert [s["name"] for s in on_disk["solutions"]] == ["a->b"]
    store.add(solution("b->c", 0.2))
    loaded = TrajectoryStore.load(tmp_path)
    assert loaded.names() == ("a->b", "b->c")
    assert loaded.get("b->c") == solution("b->c", 0.2)
    assert loaded.plan_name == "walk"
    assert [r.name for r in loaded.results()] == ["a->b", "b->c"]
    assert loaded.last().name == "b->c"


def test_replacing_a_solution_moves_it_last(tmp_path):
    store = TrajectoryStore(tmp_path)
    store.add(solution("a"))
    store.add(solution("b"))
    store.add(solution("a", 0.3))
    assert store.names() == ("b", "a") and store.get("a").final["LHipRoll"] == 0.3


def test_failed_write_leaves_the_previous_file_and_no_temporaries(tmp_path, monkeypatch):
    store = TrajectoryStore(tmp_path)
    store.add(solution("a->b"))
    before = (tmp_path / TRAJECTORY_FILE).read_text()

    def torn_dump(data, f, **kw):
        f.write('{"version": 1, "solutions": [')  # half a file, then the crash
        raise OSError("disk full")

    monkeypatch.setattr(store_mod.json, "dump", torn_dump)
    with pytest.raises(OSError, match="disk full"):
        store.add(solution("b->c"))
    assert (tmp_path / TRAJECTORY_FILE).read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [TRAJECTORY_FILE]


def test_completed_prefix_for_resume():
    store = TrajectoryStore.from_solutions([solution("a"), solution("b"), solution("d")])
    assert store.completed_prefix(["a", "b", "c", "d"]) == 2
    assert store.completed_prefix(["c", "a"]) == 0


def test_load_missing_and_malformed(tmp_path):
    with pytest.raises(FileNotFoundError):
        TrajectoryStore.load(tmp_path)
    assert len(TrajectoryStore.load(tmp_path, missing_ok=True)) == 0
    (tmp_path / TRAJECTORY_FILE).write_text('{"version": 99}')
    with pytest.raises(StoreFormatError, match="version"):
        TrajectoryStore.load(tmp_path)
    (tmp_path / TRAJECTORY_FILE).write_text("{not json")
    with pytest.raises(StoreFormatError, match="JSON"):
        TrajectoryStore.load(tmp_path)
    (tmp_path / TRAJECTORY_FILE).write_text('{"version": 1, "solutions": [{"name": "x"}]}')
    with pytest.raises(StoreFormatError, match="bad stored solution"):
        TrajectoryStore.load(tmp_path)


def test_missing_solution_raises_a_key_error():
    with pytest.raises(StoredSolutionMissingError, match="nope"):
        TrajectoryStore().get("nope")


def test_in_memory_store_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    TrajectoryStore().add(solution("a"))
    assert list(tmp_path.iterdir()) == []


def test_search_log_appends_json_lines(tmp_path):
    path = tmp_path / "searches.jsonl"
    with SearchLog(path) as log:
        log.write({"search": 1, "residual": np.array([0.5, float("nan")])})
    with SearchLog(path) as log:  # a resumed run continues the file
        log.write({"search": 2, "measurement": measurement_to_dict(make_measurement())})
    rows = SearchLog.read(path)
    assert [r["search"] for r in rows] == [1, 2]
    assert rows[0]["residual"] == [0.5, None]
    assert rows[1]["measurement"]["grf_side_n"]["right"] == pytest.approx(26.5)


def test_measurement_dict_is_plain_json():
    d = measurement_to_dict(make_measurement(cop=None, cop_undefined_reason="no load"))
    assert json.loads(json.dumps(d, allow_nan=False))["cop_undefined_reason"] == "no load"
    assert d["cop_base"] is None and len(d["forces_n"]) == 8
