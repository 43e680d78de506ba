"""benchmarks/robustness.py: the matrix file, the selection, and the sums (no simulator)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import robustness  # noqa: E402

from proprio.sweep.grid import check_grid, option_types  # noqa: E402

#: Body options the matrix names that the simulator may not have yet (those
#: runs fail as unknown options, reported per run).
BODY_OPTIONS = {
    "joint_offset_std_rad",
    "servo_kp_scale",
    "backlash_rad",
    "link_scale",
    "com_offset_m",
}


def test_the_shipped_matrix_names_its_worlds_with_the_simulators_options() -> None:
    matrix = robustness.load_matrix(robustness.MATRIX_FILE)
    assert matrix.seeds == [0, 1, 2, 3, 4]
    assert matrix.conditions["default"] == {}
    assert matrix.conditions["payload_thigh_0.3kg"] == {
        "payload_kg": "0.3",
        "payload_body": "LThigh",
    }
    types = option_types("sim")
    named = {k for options in matrix.conditions.values() for k in options}
    assert named >= BODY_OPTIONS
    for options in matrix.conditions.values():
        known = {k: [v] for k, v in options.items() if k not in BODY_OPTIONS or k in types}
        check_grid(known, types)  # a typo in a key or a value fails here


def test_conditions_are_picked_by_name_in_the_matrix_order() -> None:
    matrix = robustness.load_matrix(robustness.MATRIX_FILE)
    assert list(robustness.select(matrix, "mass_0.9,default")) == ["default", "mass_0.9"]
    with pytest.raises(robustness.MatrixError, match="--conditions nope"):
        robustness.select(matrix, "default,nope")


def test_a_matrix_without_conditions_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "m.yaml"
    bad.write_text("seeds: 0:2\n")
    with pytest.raises(robustness.MatrixError, match="conditions"):
        robustness.load_matrix(bad)
    bad.write_text('seeds: "5:2"\nconditions: {default: {}}\n')
    with pytest.raises(robustness.MatrixError, match="seeds"):
        robustness.load_matrix(bad)
    bad.write_text("seeds: 5:2\nconditions: {default: {}}\n")  # YAML: the number 302
    with pytest.raises(robustness.MatrixError, match="in quotes"):
        robustness.load_matrix(bad)


def _run(condition: str, seed: int, status: str, met: int, total: int, **kw: object) -> dict:
    finished = status in ("completed", "stopped")
    return {
        "condition": condition,
        "seed": seed,
        "status": status,
        "completed": status == "completed",
        "fell": False,
        "goals_met": met if finished else None,
        "goals_total": total if finished else None,
        "searches_total": 100 * (seed + 1) if finished else None,
        "searches_max_transition": 40 + seed if finished else None,
        "retries": 0,
        "wall_s": 10.0,
        "reason": None if finished else "unknown sim option",
        **kw,
    }


def test_the_aggregate_counts_finished_runs_and_names_the_worst() -> None:
    runs = [
        _run("default", 0, "completed", 24, 24),
        _run("default", 1, "completed", 20, 24),
        _run("mass_0.9", 0, "stopped", 6, 24, fell=True),
        _run("link_1.03", 0, "failed", 0, 0),
    ]
    agg = robustness.summarise(runs)
    assert (agg["runs"], agg["finished"], agg["failed"], agg["fell"]) == (4, 3, 1, 1)
    assert (agg["goals_met"], agg["goals_total"]) == (50, 72)
    assert agg["worst_run"] == "mass_0.9 seed 0" and agg["worst_run_share"] == 0.25
    assert agg["median_total_searches"] == 100.0  # of 100, 200, 100
    assert agg["max_transition_searches"] == 41
    t = robustness.targets(agg, "walk")
    assert not t["no_fall"] and not t["goals_met_share_ok"] and not t["every_run_finished"]
    assert t["median_total_searches_ok"] is True  # 100 <= 500
    result = {
        "per_condition": {"default": robustness.summarise(runs[:2])},
        "aggregate": agg,
        "runs": runs,
    }
    text = robustness.table(result)
    assert "link_1.03 seed 0: failed: unknown sim option" in text
    assert "  44/48" in text and "91.7 %" in text
