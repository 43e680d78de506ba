"""Wall time of one quasi-static search on the simulated rig, split by where it goes.

A search (one finite-difference probe or base point) is: command a small
joint perturbation and wait until the robot has settled, then measure --
average the load cells, capture one camera frame, detect the three AprilTags
and build the measurement.  Over N searches (alternating +/- PERTURBATION_RAD
on the four roll joints, as the probes of ``tasks/shift_cop.yaml`` do), with
the simulator's default world options, this prints per search:

- ``physics_move_s``: the ``Move.poll()`` calls until settled (MuJoCo steps,
  the 50 Hz command interpolation, the settle test);
- ``loadcells_s``: the spaced load-cell reads (physics again: each read lets a
  sample period of driver time pass) -- ``physics_s`` is the two together;
- ``rendering_s``: ``driver.capture()`` (offscreen EGL render, read-back and
  pixel noise);
- ``detection_s``: ``proprio.sensing.vision.foot_poses`` (tag detection, edge corner
  refinement, three PnP poses);
- ``sensing_s``: load cells + capture + the whole measurement (detection
  included), i.e. ``RigSensor.measure``;
- ``search_s``: all of it; and ``sim_s``, the driver time one search takes.

The sensing steps are those of :meth:`proprio.sensing.sensor.RigSensor.measure`,
called one by one so each can be timed; detection is timed by wrapping the
``foot_poses`` that :func:`proprio.sensing.pipeline.measure` calls.  The first
``--warmup`` searches (renderer creation, detector set-up) are not counted.

    python benchmarks/search_cost.py --json [--n 30] [--warmup 2] [--seed 0]

``--live`` measures instead what ``proprio run --live`` adds to a search with
a browser connected (:func:`run_live`): ``--runs`` runs of ``--task`` each
without and with the live view (alternating; headless Chromium on the page),
in CPU time, since the machine may be shared:

- ``overhead_cpu_per_search_s``: the CPU the live view spends per search --
  the publisher's hooks in the run's thread plus the server's threads (the
  stream, the record, the camera frames), each thread's own CPU clock;
- ``ab_cpu_per_search_s``: the run's process CPU with the view minus without,
  per search (a cross-check; the same simulated searches both times, but
  the whole run's CPU varies by more than the view costs: noisy);
- ``search_wall_s`` / ``search_cpu_s``: median interval between two searches
  of the live runs, in wall and in process CPU time;
- ``overhead_share_of_search_wall`` (the target: at most 0.05, for it and
  for ``ab_share_of_search_wall``) and ``overhead_share_of_search_cpu``;
  ``frames_*``: the camera frames' share; ``browser_cpu_per_search_s``,
  Chromium's own CPU (other processes, not the run's; its start-up included).

    python benchmarks/search_cost.py --json --live [--runs 3] [--task tasks/shift_cop.yaml]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from _common import bench_main, stats

import proprio.sensing.pipeline as pipeline
from proprio.drivers.sim.driver import SimDriver
from proprio.sensing.sensor import RigSensor

__all__ = ["PERTURBATION_RAD", "PROBE_JOINTS", "run", "run_live"]

#: Probe size (rad): the ``perturbation_rad`` of the shipped tasks.
PERTURBATION_RAD = 0.01
#: The joints the shift-CoP task probes, cycled through.
PROBE_JOINTS = ("LHipRoll", "LAnkleRoll", "RHipRoll", "RAnkleRoll")
#: The floating-base foot of the measurements (shift_cop's).
BASE_SIDE = "right"
#: Parts reported per search (seconds), in the order printed.
PARTS = (
    "physics_move_s",
    "loadcells_s",
    "physics_s",
    "rendering_s",
    "detection_s",
    "sensing_s",
    "search_s",
    "sim_s",
)


@contextmanager
def _timed_detection(sink: list[float]) -> Iterator[None]:
    """Time every ``foot_poses`` call :func:`proprio.sensing.pipeline.measure` makes."""
    original: Callable[..., Any] = pipeline.foot_poses

    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            sink.append(time.perf_counter() - t0)

    pipeline.foot_poses = timed  # type: ignore[assignment]
    try:
        yield
    finally:
        pipeline.foot_poses = original  # type: ignore[assignment]


def _one_search(
    driver: SimDriver, sensor: RigSensor, targets: dict[str, float], detection: list[float]
) -> dict[str, float]:
    """Command ``targets``, settle, measure; the seconds each part took."""
    sim0 = driver.now()
    t0 = time.perf_counter()
    move = driver.begin_move(targets)
    while (report := move.poll()) is None:
        pass
    t1 = time.perf_counter()
    if report.reason == "fallen":
        raise RuntimeError("the robot fell during the benchmark")
    raw = sensor.read_raw()
    t2 = time.perf_counter()
    frame = driver.capture()
    t3 = time.perf_counter()
    n_before = len(detection)
    pipeline.measure(raw, frame.image, sensor.rig, sensor.calibration, BASE_SIDE, t=frame.t)
    t4 = time.perf_counter()
    if len(detection) != n_before + 1:
        raise RuntimeError(
            "proprio.sensing.pipeline.measure no longer calls foot_poses once; "
            "update the detection timing of this benchmark"
        )
    return {
        "physics_move_s": t1 - t0,
        "loadcells_s": t2 - t1,
        "physics_s": (t1 - t0) + (t2 - t1),
        "rendering_s": t3 - t2,
        "detection_s": detection[-1],
        "sensing_s": t4 - t1,
        "search_s": t4 - t0,
        "sim_s": driver.now() - sim0,
        "settled": float(report.settled),
    }


def _gl_renderer() -> str | None:
    """The OpenGL renderer of the current context (llvmpipe = software rendering on the CPU)."""
    try:
        from OpenGL import GL

        name = GL.glGetString(GL.GL_RENDERER)
    except Exception:  # noqa: BLE001 - informational only
        return None
    return name.decode() if isinstance(name, bytes) else None


def run(args: argparse.Namespace) -> dict[str, Any]:
    t_open = time.perf_counter()
    driver = SimDriver(seed=str(args.seed))
    open_s = time.perf_counter() - t_open
    sensor = RigSensor(driver, driver.rig())
    base = {j: driver.read_joints()[j] for j in PROBE_JOINTS}
    samples: list[dict[str, float]] = []
    detection: list[float] = []
    t0 = time.perf_counter()
    try:
        with _timed_detection(detection):
            for i in range(args.warmup + args.n):
                joint = PROBE_JOINTS[(i // 2) % len(PROBE_JOINTS)]
                sign = 1.0 if i % 2 == 0 else -1.0
                targets = dict(base)
                targets[joint] = base[joint] + sign * PERTURBATION_RAD
                sample = _one_search(driver, sensor, targets, detection)
                if i >= args.warmup:
                    samples.append(sample)
        gl_renderer = _gl_renderer()  # the capture's context is still current
    finally:
        driver.close()
    result: dict[str, Any] = {"n": len(samples), "warmup": args.warmup}
    for part in PARTS:
        result[part] = stats([s[part] for s in samples])
    result["not_settled"] = int(sum(1 for s in samples if not s["settled"]))
    med_search = result["search_s"]["median"]
    result["share_of_median_search"] = {
        part: round(result[part]["median"] / med_search, 3)
        for part in ("physics_move_s", "loadcells_s", "rendering_s", "detection_s")
    }
    result["gl_renderer"] = gl_renderer
    result["driver_open_s"] = open_s
    result["wall_s"] = time.perf_counter() - t0
    result["options"] = {
        "seed": args.seed,
        "world": "defaults",
        "perturbation_rad": PERTURBATION_RAD,
        "loadcell_samples": sensor.samples,
    }
    return result


# --------------------------------------------------------------------- --live

#: The live view's budget: its CPU per search, as a share of a search's wall time.
LIVE_TARGET_SHARE = 0.05
#: The browser: the distribution's headless Chromium, a fresh profile, nothing fetched.
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--remote-debugging-port=0",  # keeps a headless Chromium open on its page
)
#: Waiting for the page to connect polls this often (s), at most this many times.
_CONNECT_POLL_S = 0.05
_CONNECT_POLLS = 2_400


def _process_tree_cpu_s(pid: int) -> float:
    """CPU seconds (user + system, reaped children included) of ``pid`` and its descendants."""
    parents: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            parents[int(entry)] = int(stat.rsplit(")", 1)[1].split()[1])
    tree, grew = {pid}, True
    while grew:
        more = {p for p, parent in parents.items() if parent in tree} - tree
        tree |= more
        grew = bool(more)
    ticks = 0
    for p in tree:
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        ticks += sum(int(f) for f in fields[11:15])  # utime stime cutime cstime
    return ticks / os.sysconf("SC_CLK_TCK")


def _timed_publisher() -> Any:
    """A LivePublisher that also notes the clocks at each search (for the search's own times)."""
    from proprio.live.publisher import LivePublisher

    class Timed(LivePublisher):
        def __init__(self) -> None:
            super().__init__()
            self.stamps: list[tuple[float, float]] = []

        def _searched(self, row: Mapping[str, Any]) -> None:
            self.stamps.append((time.perf_counter(), time.process_time()))
            super()._searched(row)

    return Timed()


def _one_run(task: str, out: Path, live: Any | None) -> tuple[dict[str, Any], float, float]:
    """A quiet ``proprio run``: (summary, process CPU s, wall s)."""
    from proprio.runner import run_task

    c0, w0 = time.process_time(), time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        summary = run_task(task, out_dir=out, quiet=True, live=live)
    return summary, time.process_time() - c0, time.perf_counter() - w0


def _live_run(task: str, out: Path) -> dict[str, Any]:
    """One run with the live view and Chromium on its page."""
    from proprio.live.server import LiveServer

    publisher = _timed_publisher()
    server = LiveServer(publisher=publisher).start()
    profile = tempfile.mkdtemp(prefix="proprio-bench-chromium-")
    browser = subprocess.Popen(
        [CHROMIUM, *CHROMIUM_ARGS, f"--user-data-dir={profile}", server.url],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        for _ in range(_CONNECT_POLLS):
            if server.clients:
                break
            time.sleep(_CONNECT_POLL_S)
        else:
            raise RuntimeError("Chromium never connected to the live view")
        browser0, server0 = _process_tree_cpu_s(browser.pid), server.cpu_s()
        frames0, frame_cpu0 = server.frames_encoded, server.frame_cpu_s
        summary, cpu, wall = _one_run(task, out, publisher)
        server_s = server.cpu_s() - server0
        frames, frame_s = server.frames_encoded - frames0, server.frame_cpu_s - frame_cpu0
        browser_s = _process_tree_cpu_s(browser.pid) - browser0
        connected = server.clients
    finally:
        server.close(grace_s=0.0)
        browser.terminate()
        browser.wait()
        shutil.rmtree(profile, ignore_errors=True)
    stamps = publisher.stamps
    return {
        "summary": summary,
        "cpu_s": cpu,
        "wall_s": wall,
        "hooks_s": publisher.hook_s,
        "server_s": server_s,
        "frames": frames,
        "frame_s": frame_s,
        "browser_s": browser_s,
        "clients": connected,
        "dropped": publisher.dropped,
        "dropped_clients": server.dropped_clients,
        "wall_between_searches": [b[0] - a[0] for a, b in zip(stamps, stamps[1:], strict=False)],
        "cpu_between_searches": [b[1] - a[1] for a, b in zip(stamps, stamps[1:], strict=False)],
    }


def run_live(args: argparse.Namespace) -> dict[str, Any]:
    """What ``--live`` with a browser connected costs a search (see the module docstring)."""
    if not Path(CHROMIUM).exists():
        raise SystemExit(f"--live needs headless Chromium at {CHROMIUM} (apt-get install chromium)")
    plain: list[tuple[dict[str, Any], float, float]] = []
    live: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="proprio-bench-live-") as tmp:
        for i in range(args.runs):
            plain.append(_one_run(args.task, Path(tmp) / f"plain{i}", None))
            live.append(_live_run(args.task, Path(tmp) / f"live{i}"))
    searches = [r["summary"]["total_searches"] for r in live]
    if len(set(searches + [s["total_searches"] for s, _, _ in plain])) != 1:
        raise RuntimeError(f"the runs searched differently: {searches}, {[p[0] for p in plain]}")
    n = searches[0]
    overhead = [(r["hooks_s"] + r["server_s"]) / n for r in live]
    ab = (
        sum(r["cpu_s"] for r in live) / len(live) - sum(cpu for _, cpu, _ in plain) / len(plain)
    ) / n
    wall = stats([x for r in live for x in r["wall_between_searches"]])
    cpu = stats([x for r in live for x in r["cpu_between_searches"]])
    worst = max(overhead)
    return {
        "task": args.task,
        "runs": args.runs,
        "searches_per_run": n,
        "overhead_cpu_per_search_s": stats(overhead),
        "hooks_cpu_per_search_s": stats([r["hooks_s"] / n for r in live]),
        "server_cpu_per_search_s": stats([r["server_s"] / n for r in live]),
        "frames_cpu_per_search_s": stats([r["frame_s"] / n for r in live]),
        "frames_per_search": stats([r["frames"] / n for r in live]),
        "ab_cpu_per_search_s": ab,
        "search_wall_s": wall,
        "search_cpu_s": cpu,
        "overhead_share_of_search_wall": round(worst / wall["median"], 4),
        "overhead_share_of_search_cpu": round(worst / cpu["median"], 4),
        "ab_share_of_search_wall": round(ab / wall["median"], 4),
        "target_share": LIVE_TARGET_SHARE,
        "within_target": max(worst, ab) / wall["median"] <= LIVE_TARGET_SHARE,
        "browser_cpu_per_search_s": stats([r["browser_s"] / n for r in live]),
        "browser_connected": all(r["clients"] >= 1 for r in live),
        "events_dropped": sum(r["dropped"] for r in live),
        "browsers_dropped": sum(r["dropped_clients"] for r in live),
        "plain_run_cpu_s": [round(cpu, 3) for _, cpu, _ in plain],
        "live_run_cpu_s": [round(r["cpu_s"], 3) for r in live],
        "plain_run_wall_s": [round(w, 3) for _, _, w in plain],
        "live_run_wall_s": [round(r["wall_s"], 3) for r in live],
        "timing": "CPU: time.process_time (the run's process) and per-thread CPU clocks "
        "(the server's threads); Chromium's from /proc",
    }


def _args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=int, default=30, help="searches timed")
    p.add_argument("--warmup", type=int, default=2, help="searches run first and not timed")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--live", action="store_true", help="measure the live view's cost instead")
    p.add_argument("--runs", type=int, default=3, help="--live: runs with and without the view")
    p.add_argument("--task", default="tasks/shift_cop.yaml", help="--live: the task run")


def _measure(args: argparse.Namespace) -> dict[str, Any]:
    return run_live(args) if args.live else run(args)


if __name__ == "__main__":
    bench_main(__doc__.splitlines()[0], _measure, _args)
