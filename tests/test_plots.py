"""``proprio plot``: the walk figures from a run directory, whole or cut short.

The run directories here are synthetic but written by the real writers
(:class:`proprio.behaviours.store.SearchLog`, :func:`proprio.behaviours.store.measurement_to_dict`
of real :class:`~proprio.sensing.measurement.Measurement` objects), so a change of the
log format shows up here and not first on a robot.  No simulator is needed.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.image import imread

from proprio.behaviours.store import SearchLog, measurement_to_dict, write_json_atomic
from proprio.cli import main
from proprio.contracts import SIDES, Side
from proprio.plots import walk
from proprio.plotting import PlotError, plot_run
from proprio.sensing.measurement import Measurement
from proprio.sensing.transforms import pose_matrix, pose_vector, yaw_only
from proprio.tasks.terms.clearance import CLEARANCE

#: The PNG file signature.
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
#: A real figure is tens of kB; an empty canvas compresses to a few hundred bytes.
MIN_PNG_BYTES = 5_000
#: Where the synthetic shoes stand in the world-tag frame (m), like the sim rig.
RIGHT_START = np.array([-0.24, -0.236, 0.0])
SPACING_M = 0.113
ROLL_JOINTS = ("LHipRoll", "LAnkleRoll", "RHipRoll", "RAnkleRoll")


@dataclass(frozen=True)
class FakeTransition:
    """A transition of the synthetic run: targets in the base foot's floating base."""

    name: str
    base: Side
    cop_target: tuple[float, float]
    moving_target: tuple[float, float]  # x, y of the other foot
    updates: int = 4


THREE = (
    FakeTransition("a_b", "right", (0.0, 0.0), (0.0, SPACING_M)),
    FakeTransition("b_d", "right", (0.015, 0.0), (0.03, SPACING_M)),
    FakeTransition("onto_left", "left", (0.0, 0.0), (-0.03, -SPACING_M)),
)


def _measurement(
    feet: dict[Side, np.ndarray], base: Side, cop_world: np.ndarray | None, *, pose_lists: bool
) -> dict[str, Any]:
    """A logged measurement (the real serializer), feet as 4x4 or as pose vectors."""
    T_base = yaw_only(feet[base])
    inv = np.linalg.inv(T_base)
    cop_base = None if cop_world is None else (inv @ np.r_[cop_world, 0.0, 1.0])[:2]
    m = Measurement(
        t=0.0,
        raw_v=np.zeros(8),
        forces_n=np.full(8, 6.6),
        grf_n=53.0,
        grf_side_n={"left": 26.5, "right": 26.5},
        feet_world=feet,
        base_side=base,
        feet_base={s: pose_vector(inv @ feet[s]) for s in SIDES},
        cop_base=cop_base,
        cop_world=cop_world,
        cells_base=np.zeros((8, 2)),
        tags_detected=(0, 1, 2),
        cop_undefined_reason=None if cop_world is not None else "no load",
    )
    d = measurement_to_dict(m)
    if pose_lists:
        d["feet_world"] = {s: pose_vector(T).tolist() for s, T in feet.items()}
    return d


def _row(
    tr: FakeTransition,
    update: int,
    search: int,
    kind: str,
    cost: float,
    feet: dict[Side, np.ndarray],
    cop: np.ndarray | None,
    *,
    pose_lists: bool,
    joint: str | None = None,
    sign: int = 0,
) -> dict[str, Any]:
    return {
        "transition": tr.name,
        "update": update,
        "search": search,
        "kind": kind,
        "joint": joint,
        "sign": sign,
        "delta_rad": 0.01 * sign,
        "t": float(search),
        "q_commanded": dict.fromkeys(ROLL_JOINTS, 0.0),
        "q_measured": {},
        "imu": {"roll_rad": 0.0, "pitch_rad": 0.0},
        "cost": cost,
        "residual": [0.0] * 14,
        "cop_error_mm": 10.0,
        "foot_error_mm": 1.0,
        "measurement": _measurement(feet, base=tr.base, cop_world=cop, pose_lists=pose_lists),
    }


def write_run(
    run_dir: Path,
    transitions: Sequence[FakeTransition] = THREE,
    *,
    abort_in: str | None = None,
    plan: bool = True,
    summary: bool = True,
    torn_last_line: bool = False,
    pose_lists: bool = False,
    undefined_cop_every: int = 0,
) -> Path:
    """A run directory in the runner's formats; ``abort_in`` stops that transition halfway."""
    run_dir.mkdir(parents=True, exist_ok=True)
    feet: dict[Side, np.ndarray] = {
        "right": pose_matrix(RIGHT_START, np.zeros(3)),
        "left": pose_matrix(RIGHT_START + [0.0, SPACING_M, 0.0], np.zeros(3)),
    }
    cop = 0.5 * (feet["left"][:2, 3] + feet["right"][:2, 3])
    results: list[dict[str, Any]] = []
    n = 0
    with SearchLog(run_dir / "searches.jsonl") as log:
        for tr in transitions:
            moving: Side = "left" if tr.base == "right" else "right"
            T_base = yaw_only(feet[tr.base])
            cop_goal = (T_base @ [*tr.cop_target, 0.0, 1.0])[:2]
            foot_goal = (T_base @ [*tr.moving_target, 0.0, 1.0])[:3]
            updates = tr.updates // 2 if tr.name == abort_in else tr.updates
            search = 0
            for k in range(updates + 1):
                cost = 10.0 * 0.3**k
                search += 1
                n += 1
                c = None if undefined_cop_every and n % undefined_cop_every == 0 else cop
                log.write(_row(tr, k, search, "base", cost, feet, c, pose_lists=pose_lists))
                if k == updates:
                    break
                for joint in ROLL_JOINTS[:2]:
                    for sign in (1, -1):
                        search += 1
                        jitter = {s: T.copy() for s, T in feet.items()}
                        jitter[moving][1, 3] += 0.001 * sign
                        log.write(
                            _row(
                                tr,
                                k,
                                search,
                                "probe",
                                cost * 1.01,
                                jitter,
                                cop,
                                pose_lists=pose_lists,
                                joint=joint,
                                sign=sign,
                            )
                        )
                cop = cop + 0.5 * (cop_goal - cop)
                feet[moving] = feet[moving].copy()
                feet[moving][:3, 3] += 0.5 * (foot_goal - feet[moving][:3, 3])
            if tr.name == abort_in:
                break
            results.append(
                {
                    "name": tr.name,
                    "updates": updates,
                    "searches": search,
                    "initial_cost": 10.0,
                    "final_cost": 10.0 * 0.3**updates,
                    "converged": tr.name != "a_b",
                    "reason": "max_updates" if tr.name == "a_b" else "cost_threshold",
                    "cop_error_mm": 1.0,
                    "foot_error_mm": 1.0,
                }
            )
    if torn_last_line:
        with (run_dir / "searches.jsonl").open("a", encoding="utf-8") as f:
            f.write('{"transition": "b_d", "update": 3, "sear')
    if plan:
        write_json_atomic(
            run_dir / "plan.json",
            {
                "name": "synthetic",
                "transitions": [
                    {
                        "name": tr.name,
                        "joints": list(ROLL_JOINTS),
                        "objective": {
                            "base_side": tr.base,
                            "terms": {
                                "cop": {"target_m": list(tr.cop_target), "weight": [1e4, 1e4]},
                                "feet": {
                                    "targets": {
                                        tr.base: [0.0] * 6,
                                        ("left" if tr.base == "right" else "right"): [
                                            *tr.moving_target,
                                            0.0,
                                            0.0,
                                            0.0,
                                            0.0,
                                        ],
                                    },
                                    "weight": [1e4] * 6,
                                },
                            },
                        },
                        "convergence": {"cost_threshold": 0.01},
                    }
                    for tr in transitions
                ],
            },
        )
    if summary:
        write_json_atomic(
            run_dir / "summary.json",
            {
                "task": "synthetic",
                "completed": abort_in is None,
                "transitions": results,
                "abort": None if abort_in is None else {"kind": "fallen", "reason": "tilt"},
                "current": None if abort_in is None else {"name": abort_in},
            },
        )
    return run_dir


#: The figures of a run without the plate gap in its log, named after its task.
SYNTHETIC_PNGS = {"synthetic_cost.png", "synthetic_cop.png", "synthetic_feet.png"}


def assert_pngs(paths: Sequence[Path], run_dir: Path) -> None:
    names = {p.name for p in paths}
    assert names == SYNTHETIC_PNGS
    for p in paths:
        assert p.parent == run_dir
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC, p
        assert len(data) > MIN_PNG_BYTES, (p, len(data))
        img = imread(p)
        assert img.shape[0] > 300 and img.shape[1] > 300
        assert float(np.ptp(img)) > 0.5  # something was drawn, not a blank canvas


def test_complete_run_writes_three_pngs(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run")
    assert_pngs(walk.plot(run_dir), run_dir)
    run = walk.load_run(run_dir)
    assert [s.status for s in run.segments] == ["stopped", "converged", "converged"]
    assert run.title == "synthetic"


def test_the_dispatcher_finds_the_walk_family(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", THREE[:1])
    assert {p.name for p in plot_run(run_dir)} == SYNTHETIC_PNGS


def test_aborted_run_without_plan_and_with_a_torn_line(tmp_path: Path) -> None:
    """A fall mid-transition: partial log, a half-written row, no plan.json."""
    run_dir = write_run(tmp_path / "run", abort_in="b_d", plan=False, torn_last_line=True)
    assert_pngs(walk.plot(run_dir), run_dir)
    run = walk.load_run(run_dir)
    assert run.skipped_lines == 1
    assert not run.has_plan
    assert [(s.name, s.status) for s in run.segments] == [("a_b", "stopped"), ("b_d", "aborted")]
    assert "stopped in b_d: fallen" in run.title


def test_killed_run_without_summary(tmp_path: Path) -> None:
    """``kill -9``: only the log (and the plan) exist."""
    run_dir = write_run(tmp_path / "run", abort_in="onto_left", summary=False)
    assert_pngs(walk.plot(run_dir), run_dir)
    assert {s.status for s in walk.load_run(run_dir).segments} == {"unknown"}


def test_pose_lists_and_undefined_cops(tmp_path: Path) -> None:
    """Feet logged as [x, y, z, a, b, g] lists; some searches without a CoP."""
    run_dir = write_run(tmp_path / "run", pose_lists=True, undefined_cop_every=3)
    assert_pngs(walk.plot(run_dir), run_dir)


def test_pose_list_and_matrix_are_the_same_pose() -> None:
    T = pose_matrix(np.array([0.1, -0.2, 0.003]), np.array([0.01, -0.02, 0.3]))
    assert np.allclose(walk._as_pose(pose_vector(T).tolist()), T)
    assert np.allclose(walk._as_pose(T.tolist()), T)
    assert walk._as_pose(None) is None
    assert walk._as_pose([1.0, 2.0]) is None


def test_cop_target_is_placed_in_the_base_foots_yaw_frame(tmp_path: Path) -> None:
    """A target 15 mm ahead of a base foot turned 90 deg left lies 15 mm to its left."""
    yaw = np.pi / 2
    base = pose_matrix(np.array([0.2, 0.1, 0.0]), np.array([0.05, 0.02, yaw]))
    seg = walk.Segment(
        name="t",
        attempt=1,
        first_index=0,
        objective={"base_side": "right", "terms": {"cop": {"target_m": [0.015, 0.0]}}},
    )
    seg.rows.append(
        {
            "transition": "t",
            "update": 0,
            "search": 1,
            "kind": "base",
            "measurement": {"feet_world": {"right": base.tolist()}},
        }
    )
    assert np.allclose(walk._cop_target_world(seg), [0.2, 0.115])


def test_a_resumed_transition_is_a_second_attempt(tmp_path: Path) -> None:
    """--resume appends to the log: the restarted search count starts attempt 2."""
    run_dir = write_run(tmp_path / "run", THREE[:2], abort_in="b_d")
    write_run(tmp_path / "again", THREE[1:2])
    with (run_dir / "searches.jsonl").open("a", encoding="utf-8") as f:
        f.write((tmp_path / "again" / "searches.jsonl").read_text(encoding="utf-8"))
    summary = json.loads((run_dir / "summary.json").read_text())
    summary["transitions"].append({"name": "b_d", "converged": True, "reason": "cost_threshold"})
    (run_dir / "summary.json").write_text(json.dumps(summary))
    run = walk.load_run(run_dir)
    assert [(s.label, s.status) for s in run.segments] == [
        ("a_b", "stopped"),
        ("b_d", "aborted"),
        ("b_d (attempt 2)", "converged"),
    ]
    assert_pngs(walk.plot(run_dir), run_dir)


def test_empty_log_draws_nothing(tmp_path: Path) -> None:
    (tmp_path / "searches.jsonl").write_text("")
    assert walk.plot(tmp_path) == []
    with pytest.raises(PlotError, match="nothing to plot"):
        plot_run(tmp_path)


def test_cli_on_an_empty_directory_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "nothing to plot" in err and "searches.jsonl" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_cli_on_a_missing_directory_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["plot", str(tmp_path / "nope")]) == 2
    assert "no such run directory" in capsys.readouterr().err


def test_cli_prints_the_files_it_wrote(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run_dir = write_run(tmp_path / "run", THREE[:1])
    assert main(["plot", str(run_dir)]) == 0
    out = capsys.readouterr().out
    for name in sorted(SYNTHETIC_PNGS):
        assert f"wrote {run_dir / name}" in out


def test_a_log_with_the_plate_gap_also_draws_the_gap(tmp_path: Path) -> None:
    """Logs that carry ``shoe_gap_m`` get TASK_gap.png; the touching line is drawn."""
    run_dir = write_run(tmp_path / "run")
    path = run_dir / "searches.jsonl"
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    for i, row in enumerate(rows):
        row["measurement"]["shoe_gap_m"] = max(0.0, 0.012 - 0.0005 * i)
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    written = {p.name: p for p in walk.plot(run_dir)}
    gap = CLEARANCE.plot
    assert gap is not None and gap.figure == "gap"
    assert set(written) == SYNTHETIC_PNGS | {"synthetic_gap.png"}
    img = imread(written["synthetic_gap.png"])
    assert img.shape[0] > 300 and float(np.ptp(img)) > 0.5
    # without the gap in the log (older runs) there is no gap figure
    assert walk.plot_term(walk.load_run(write_run(tmp_path / "old")), gap, tmp_path / "g") is None
