"""Sensing accuracy against the simulator's ground truth.

Over N random double-support postures (lateral sway with the roll joints,
forward lean and crouch with the pitch joints), the controller's own
measurement (vision for the feet, Eq. 2 over the 8 cells for the CoP, with the
world's default noise) is compared with the simulator's truth:

- foot position error: |p_vision - p_true| per foot, mm (shoe frame origin,
  world-tag frame);
- foot rotation error: angle of R_vision^T R_true per foot, degrees;
- CoP error: |CoP_Eq2 - CoP_contacts|, mm, in the world-tag frame.

    python benchmarks/sensing_accuracy.py --json [--n 50] [--seed 0] [--driver-opt robot=op3]

The postures are offsets from the robot's own stand posture (the driver's
``postures()["stand"]``), so the same benchmark runs on every robot.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
from _common import bench_main, stats

from proprio.contracts import driver_postures
from proprio.drivers.sim.driver import SimDriver
from proprio.sensing.sensor import RigSensor

#: Posture ranges (rad): lateral sway, forward lean, crouch.
SWAY_RAD, LEAN_RAD, CROUCH_RAD = 0.12, 0.08, 0.12


def random_posture(rng: np.random.Generator, stand: dict[str, float]) -> dict[str, float]:
    """A double-support posture around ``stand``: both feet stay flat (parallelogram legs)."""
    sway = rng.uniform(-SWAY_RAD, SWAY_RAD)
    lean = rng.uniform(-LEAN_RAD, LEAN_RAD)
    crouch = rng.uniform(-0.5 * CROUCH_RAD, CROUCH_RAD)
    q: dict[str, float] = {}
    for s in "LR":
        q[f"{s}HipRoll"] = stand[f"{s}HipRoll"] + sway
        q[f"{s}AnkleRoll"] = stand[f"{s}AnkleRoll"] - sway
        q[f"{s}HipPitch"] = stand[f"{s}HipPitch"] - crouch - lean
        q[f"{s}KneePitch"] = stand[f"{s}KneePitch"] + 2 * crouch
        q[f"{s}AnklePitch"] = stand[f"{s}AnklePitch"] - crouch + lean
    return q


def rotation_error_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def run(args: argparse.Namespace) -> dict[str, Any]:
    rng = np.random.default_rng(args.seed)
    options = {"seed": str(args.seed), **dict(o.split("=", 1) for o in args.driver_opt or ())}
    driver = SimDriver(**options)
    sensor = RigSensor(driver, driver.rig())
    stand = dict(driver_postures(driver)["stand"])
    pos_err, rot_err, cop_err, skipped = [], [], [], 0
    t0 = time.perf_counter()
    try:
        for _ in range(args.n):
            report = driver.move_to(random_posture(rng, stand))
            if report.reason == "fallen":
                raise RuntimeError("the robot fell during the benchmark")
            m = sensor.measure("right")
            gt = driver.simulator_ground_truth()
            if gt.cop_world is None or m.cop_world is None:
                skipped += 1
                continue
            for side in ("left", "right"):
                Tm, Tt = m.feet_world[side], gt.shoe_poses[side]
                pos_err.append(1e3 * float(np.linalg.norm(Tm[:3, 3] - Tt[:3, 3])))
                rot_err.append(rotation_error_deg(Tm[:3, :3], Tt[:3, :3]))
            cop_err.append(1e3 * float(np.linalg.norm(m.cop_world - gt.cop_world)))
    finally:
        driver.close()
    return {
        "n": len(cop_err),
        "skipped": skipped,
        "foot_pos_err_mm": stats(pos_err),
        "foot_rot_err_deg": stats(rot_err),
        "cop_err_mm": stats(cop_err),
        "wall_s": time.perf_counter() - t0,
        "options": {
            "seed": args.seed,
            "loadcell_noise_n": "default",
            "camera_noise": "default",
            **options,
        },
    }


def _args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=int, default=50, help="number of random postures")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--driver-opt", action="append", metavar="KEY=VALUE", help="sim world option, repeatable"
    )


if __name__ == "__main__":
    bench_main(__doc__.splitlines()[0], run, _args)
