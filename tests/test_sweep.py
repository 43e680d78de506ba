"""``proprio sweep`` on a real local Ray, with the simulator (``tasks/shift_cop.yaml``).

One Ray for the module (starting one costs seconds); each sweep starts its
own warm workers in it.  The checks read what a user reads: the exit status,
``sweep.json``, the run directories, the table and the heatmap.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

import pytest

from proprio.cli import main
from proprio.errors import EXIT_OK, EXIT_STOPPED

ray = pytest.importorskip("ray")

pytestmark = pytest.mark.sim

ROOT = Path(__file__).resolve().parents[1]
TASK = str(ROOT / "tasks" / "shift_cop.yaml")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
#: The Ray of this module: two CPUs, as many as the sweeps below use.
RAY_CPUS = 2
RAY_OBJECT_STORE_BYTES = 100 * 1024 * 1024


#: Ray and its workers run this much nicer than the tests beside them: with
#: ``-n 2`` on two cores the sweep's two simulations share the machine with
#: another test, and the NAO emulator tests wait on 2 s call timeouts.
RAY_NICENESS = 10


@pytest.fixture(scope="module")
def local_ray():
    mine = os.getpriority(os.PRIO_PROCESS, 0)
    os.setpriority(os.PRIO_PROCESS, 0, mine + RAY_NICENESS)  # Ray's processes inherit it
    try:
        ray.init(
            num_cpus=RAY_CPUS,
            include_dashboard=False,
            log_to_driver=False,
            object_store_memory=RAY_OBJECT_STORE_BYTES,
        )
    finally:
        with contextlib.suppress(PermissionError):  # lowering it back needs the right
            os.setpriority(os.PRIO_PROCESS, 0, mine)
    yield
    ray.shutdown()


def _sweep(out: Path, *extra: str) -> int:
    return main(["sweep", TASK, "--out", str(out), "--workers", "2", "--quiet", *extra])


def _runs(out: Path) -> dict[tuple[str, int], dict]:
    data = json.loads((out / "sweep.json").read_text())
    return {(r["condition"], r["seed"]): r for r in data["runs"]}


def test_two_seeds_on_two_workers_then_a_second_call_reuses_both(
    local_ray, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sweep"
    assert _sweep(out, "--seeds", "0:2") == EXIT_OK
    table = capsys.readouterr().out
    assert "default" in table and "2/2" in table  # the condition's row: goals met 2 of 2

    data = json.loads((out / "sweep.json").read_text())
    assert data["engine"]["name"] == "ray" and data["engine"]["workers"] == 2
    assert data["grid"]["seeds"] == [0, 1]
    runs = _runs(out)
    assert set(runs) == {("default", 0), ("default", 1)}
    for seed in (0, 1):
        r = runs[("default", seed)]
        summary = json.loads((out / r["dir"] / "summary.json").read_text())
        assert r["status"] == "completed" and r["completed"] and not r["fell"]
        assert r["reused"] is False and r["reason"] is None
        assert r["goals_met"] == summary["goals_met"] == summary["goals_total"] == r["goals_total"]
        assert r["total_searches"] == summary["total_searches"] > 0
        assert summary["driver_options"]["seed"] == str(seed)
        assert r["wall_s"] > 0
    # the task the workers ran is kept in the sweep directory
    (task,) = data["tasks"].values()
    assert (out / task["file"]).read_text() == Path(TASK).read_text()

    assert main(["plot", str(out)]) == EXIT_OK
    png = out / "sweep_goals.png"
    assert png.read_bytes()[:8] == PNG_MAGIC

    logs = {s: (out / runs[("default", s)]["dir"] / "searches.jsonl") for s in (0, 1)}
    before = {s: (p.stat().st_mtime_ns, p.read_bytes()) for s, p in logs.items()}
    capsys.readouterr()
    assert _sweep(out, "--seeds", "0:2") == EXIT_OK
    again = _runs(out)
    assert all(again[("default", s)]["reused"] for s in (0, 1))
    assert {s: (p.stat().st_mtime_ns, p.read_bytes()) for s, p in logs.items()} == before
    assert [again[k]["total_searches"] for k in sorted(again)] == [
        runs[k]["total_searches"] for k in sorted(runs)
    ]


def test_a_run_the_driver_refuses_fails_alone(
    local_ray, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sweep"
    assert _sweep(out, "--seeds", "0", "--set", "mass_scale=-1,1") == EXIT_STOPPED
    shown = capsys.readouterr().out
    runs = _runs(out)
    bad, good = runs[("mass_scale=-1", 0)], runs[("mass_scale=1", 0)]
    assert bad["status"] == "failed" and not bad["completed"]
    assert "mass_scale" in bad["reason"] and "-1" in bad["reason"]
    assert bad["reason"] in shown  # the table is followed by the failed run and its reason
    assert good["status"] == "completed" and good["goals_total"] >= 1
    assert (out / good["dir"] / "summary.json").is_file()


def test_a_run_past_its_timeout_is_stopped_and_reported(local_ray, tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    # a shift_cop run renders and settles 14 searches: it cannot end in a millisecond
    status = main(
        ["sweep", TASK, "--out", str(out), "--workers", "1", "--quiet", "--run-timeout", "0.001"]
    )
    assert status == EXIT_STOPPED
    (run,) = _runs(out).values()
    assert run["status"] == "timeout" and "--run-timeout" in run["reason"]
    assert not (out / run["dir"] / "summary.json").exists()
