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
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from _common import bench_main, stats

import proprio.sensing.pipeline as pipeline
from proprio.drivers.sim.driver import SimDriver
from proprio.sensing.sensor import RigSensor

__all__ = ["PERTURBATION_RAD", "PROBE_JOINTS", "run"]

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


def _args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=int, default=30, help="searches timed")
    p.add_argument("--warmup", type=int, default=2, help="searches run first and not timed")
    p.add_argument("--seed", type=int, default=0)


if __name__ == "__main__":
    bench_main(__doc__.splitlines()[0], run, _args)
