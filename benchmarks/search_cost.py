"""Wall and CPU time of one quasi-static search on the simulated rig, split by where it goes.

A search (one finite-difference probe or base point) is: command a small
joint perturbation and wait until the robot has settled, then measure --
average the load cells, capture one camera frame, detect the three AprilTags
and build the measurement.  Over N searches (alternating +/- PERTURBATION_RAD
on the four roll joints, as the probes of ``tasks/shift_cop.yaml`` do), with
the simulator's default world options, this prints per search (seconds; each
part's ``median``, ``mean``, ``p95``, ``max``), as wall time under ``wall`` and
as this process's CPU time (all its threads, the software GL rasteriser's
included) under ``cpu``:

- ``move_s``: the ``Move.poll()`` calls until the command has come out of the
  50 Hz interpolation and its delay line (MuJoCo steps, the command ticks);
- ``settle_s``: the polls from then until the settle report (physics and the
  settle test);
- ``loadcells_s``: the spaced load-cell reads (physics again: each read lets a
  sample period of driver time pass);
- ``render_s``: the camera frame, as :class:`proprio.sensing.sensor.RigSensor`
  takes it: ``driver.capture_regions()`` (offscreen EGL render of the regions
  around the tags, read-back, pixel noise), or ``driver.capture()`` with
  ``--camera full``;
- ``detect_s``: ``proprio.sensing.vision.foot_poses`` (tag detection, edge
  corner refinement, three PnP poses);
- ``measure_other_s``: the rest of :func:`proprio.sensing.pipeline.measure`
  (calibration, Eq. 2, the floating base);
- ``search_s``: all of it; and ``sim_s``, the driver time one search takes.

Move and settle are told apart by timing the moment the command has come out
of the delay line (a wrapper around the simulator's settle test); detection
by wrapping the ``foot_poses`` that :func:`proprio.sensing.pipeline.measure`
calls.  The first ``--warmup`` searches (renderer creation, detector set-up)
are not counted.  ``system`` names the machine (CPU model, cores, the cores
this process may run on, load averages at start and end), the packages and
the GL renderer.  The machine is shared: compare ``cpu`` between versions;
``wall`` counts waiting for other processes too.  On one core:

    taskset -c 1 python benchmarks/search_cost.py --json [--n 60] [--warmup 2] [--seed 0]
                                                         [--camera regions|full]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from importlib import metadata
from typing import Any

import numpy as np
import proprio.sensing.pipeline as pipeline
from _common import bench_main, stats
from proprio.drivers.sim.driver import SimDriver, SimMove
from proprio.sensing.sensor import RigSensor

__all__ = ["PERTURBATION_RAD", "PROBE_JOINTS", "run"]

#: Probe size (rad): the ``perturbation_rad`` of the shipped tasks.
PERTURBATION_RAD = 0.01
#: The joints the shift-CoP task probes, cycled through.
PROBE_JOINTS = ("LHipRoll", "LAnkleRoll", "RHipRoll", "RAnkleRoll")
#: The floating-base foot of the measurements (shift_cop's).
BASE_SIDE = "right"
#: Parts of a search, in the order they happen (they add up to ``search_s``).
PARTS = ("move_s", "settle_s", "loadcells_s", "render_s", "detect_s", "measure_other_s")
#: Packages whose versions the result names.
PACKAGES = ("mujoco", "numpy", "opencv-python-headless", "scipy")

_Clock = tuple[float, float]  # (perf_counter, process_time)


def _now() -> _Clock:
    return time.perf_counter(), time.process_time()


@contextmanager
def _timed_detection(sink: list[_Clock]) -> Iterator[None]:
    """Time every ``foot_poses`` call :func:`proprio.sensing.pipeline.measure` makes."""
    original: Callable[..., Any] = pipeline.foot_poses

    def timed(*args: Any, **kwargs: Any) -> Any:
        w0, c0 = _now()
        try:
            return original(*args, **kwargs)
        finally:
            w1, c1 = _now()
            sink.append((w1 - w0, c1 - c0))

    pipeline.foot_poses = timed  # type: ignore[assignment]
    try:
        yield
    finally:
        pipeline.foot_poses = original  # type: ignore[assignment]


@contextmanager
def _timed_settle_start(sink: list[_Clock]) -> Iterator[None]:
    """Record the clocks when each move's command has come out of the delay line.

    That is when the simulator's settle test starts its window: the moment
    ``SimMove._check`` first sets the time the robot was commanded to.
    """
    original = SimMove._check

    def check(move: SimMove) -> Any:
        before = move._t_moved
        out = original(move)
        if before is None and move._t_moved is not None:
            sink.append(_now())
        return out

    SimMove._check = check  # type: ignore[method-assign]
    try:
        yield
    finally:
        SimMove._check = original  # type: ignore[method-assign]


def _one_search(
    driver: SimDriver,
    sensor: RigSensor,
    targets: dict[str, float],
    camera: str,
    detection: list[_Clock],
    settle_start: list[_Clock],
) -> dict[str, Any]:
    """Command ``targets``, settle, measure; the wall and CPU seconds each part took."""
    sim0 = driver.now()
    n_settle = len(settle_start)
    t0 = _now()
    move = driver.begin_move(targets)
    while (report := move.poll()) is None:
        pass
    t1 = _now()
    if report.reason == "fallen":
        raise RuntimeError("the robot fell during the benchmark")
    # a move that never left its delay line (a timeout) counts as moving throughout
    t_settle = settle_start[-1] if len(settle_start) > n_settle else t1
    raw = sensor.read_raw()
    t2 = _now()
    if camera == "regions":
        frame = driver.capture_regions()
        t_frame, image = frame.t, frame.regions
    else:
        full = driver.capture()
        t_frame, image = full.t, full.image
    t3 = _now()
    n_before = len(detection)
    pipeline.measure(raw, image, sensor.rig, sensor.calibration, BASE_SIDE, t=t_frame)
    t4 = _now()
    if len(detection) != n_before + 1:
        raise RuntimeError(
            "proprio.sensing.pipeline.measure no longer calls foot_poses once; "
            "update the detection timing of this benchmark"
        )
    out: dict[str, Any] = {"sim_s": driver.now() - sim0, "settled": report.settled}
    for k, clock in (("wall", 0), ("cpu", 1)):
        det = detection[-1][clock]
        out[k] = {
            "move_s": t_settle[clock] - t0[clock],
            "settle_s": t1[clock] - t_settle[clock],
            "loadcells_s": t2[clock] - t1[clock],
            "render_s": t3[clock] - t2[clock],
            "detect_s": det,
            "measure_other_s": t4[clock] - t3[clock] - det,
            "search_s": t4[clock] - t0[clock],
        }
    return out


def _gl_renderer() -> str | None:
    """The OpenGL renderer of the current context (llvmpipe = software rendering on the CPU)."""
    try:
        from OpenGL import GL

        name = GL.glGetString(GL.GL_RENDERER)
    except Exception:  # noqa: BLE001 - informational only
        return None
    return name.decode() if isinstance(name, bytes) else None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _system(load_start: tuple[float, float, float]) -> dict[str, Any]:
    return {
        "cpu_model": _cpu_model(),
        "cores": os.cpu_count(),
        "cores_usable": len(os.sched_getaffinity(0)),
        "load_average_start": [round(x, 2) for x in load_start],
        "load_average_end": [round(x, 2) for x in os.getloadavg()],
        "packages": _versions(),
        "lp_num_threads": os.environ.get("LP_NUM_THREADS"),
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    load_start = os.getloadavg()
    t_open = time.perf_counter()
    driver = SimDriver(seed=str(args.seed))
    open_s = time.perf_counter() - t_open
    sensor = RigSensor(driver, driver.rig())
    base = {j: driver.read_joints()[j] for j in PROBE_JOINTS}
    samples: list[dict[str, Any]] = []
    detection: list[_Clock] = []
    settle_start: list[_Clock] = []
    pixels: list[int] = []
    t0 = time.perf_counter()
    try:
        with _timed_detection(detection), _timed_settle_start(settle_start):
            for i in range(args.warmup + args.n):
                joint = PROBE_JOINTS[(i // 2) % len(PROBE_JOINTS)]
                sign = 1.0 if i % 2 == 0 else -1.0
                targets = dict(base)
                targets[joint] = base[joint] + sign * PERTURBATION_RAD
                sample = _one_search(driver, sensor, targets, args.camera, detection, settle_start)
                if i >= args.warmup:
                    samples.append(sample)
        gl_renderer = _gl_renderer()  # the capture's context is still current
        if args.camera == "regions":
            pixels = [r.image.shape[0] * r.image.shape[1] for r in driver.capture_regions().regions]
        else:
            pixels = [int(np.prod(driver.capture().image.shape[:2]))]
    finally:
        driver.close()
    result: dict[str, Any] = {"n": len(samples), "warmup": args.warmup, "camera": args.camera}
    for clock in ("wall", "cpu"):
        result[clock] = {
            part: stats([s[clock][part] for s in samples]) for part in (*PARTS, "search_s")
        }
    result["sim_s"] = stats([s["sim_s"] for s in samples])
    result["not_settled"] = int(sum(1 for s in samples if not s["settled"]))
    med = result["cpu"]["search_s"]["median"]
    result["cpu_share_of_median_search"] = {
        part: round(result["cpu"][part]["median"] / med, 3) for part in PARTS
    }
    result["frame_pixels"] = {"regions": len(pixels), "total": int(sum(pixels))}
    result["gl_renderer"] = gl_renderer
    result["driver_open_s"] = open_s
    result["wall_s"] = time.perf_counter() - t0
    result["options"] = {
        "seed": args.seed,
        "world": "defaults",
        "perturbation_rad": PERTURBATION_RAD,
        "loadcell_samples": sensor.samples,
    }
    result["system"] = _system(load_start)
    return result


def _args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=int, default=60, help="searches timed")
    p.add_argument("--warmup", type=int, default=2, help="searches run first and not timed")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--camera",
        choices=("regions", "full"),
        default="regions",
        help="regions: the region readout the sensor uses (default); full: whole frames",
    )


if __name__ == "__main__":
    bench_main(__doc__.splitlines()[0], run, _args)
