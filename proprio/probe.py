"""``proprio probe``: one snapshot of all the controller can see.

Positions are metres in the world-tag frame, angles radians.  For the
simulator the ground truth is put beside the measurement (and only here, in
tests and in benchmarks is it ever read).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from proprio.contracts import SIDES
from proprio.sensing.transforms import pose_vector

__all__ = ["ground_truth_dict", "probe_snapshot"]


def _list(a: Any) -> Any:
    return None if a is None else np.asarray(a, dtype=float).round(6).tolist()


def ground_truth_dict(driver: Any) -> dict[str, Any] | None:
    """The simulator's truth in the probe's keys, or None for a real robot."""
    accessor = getattr(driver, "simulator_ground_truth", None)
    if accessor is None:
        return None
    gt = accessor()
    return {
        "load_cells": {"force_n": _list(gt.cell_forces_n)},
        "grf_n": float(gt.grf_n),
        "cop_m": _list(gt.cop_world),
        "feet": {side: _list(pose_vector(gt.shoe_poses[side])) for side in SIDES},
        "weight_n": float(gt.weight_n),
    }


def probe_snapshot(
    driver: Any,
    calibration: np.ndarray,
    *,
    base_side: str = "right",
    image_path: Path | None = None,
) -> dict[str, Any]:
    """Measure once and return the probe's JSON structure."""
    from proprio.sensing.sensor import RigSensor

    sensor = RigSensor(driver, driver.rig(), calibration=calibration)
    m = sensor.measure(base_side)  # type: ignore[arg-type]
    snap: dict[str, Any] = {
        "joints": {k: round(float(v), 6) for k, v in driver.read_joints().items()},
        "load_cells": {"raw": _list(m.raw_v), "force_n": _list(m.forces_n)},
        "grf_n": float(m.grf_n),
        "grf_side_n": {k: float(v) for k, v in m.grf_side_n.items()},
        "cop_m": _list(m.cop_world),
        "cop_undefined_reason": m.cop_undefined_reason,
        "feet": {side: _list(pose_vector(m.feet_world[side])) for side in SIDES},
        "feet_in_base": {side: _list(m.feet_base[side]) for side in SIDES},
        "base_side": m.base_side,
        "tags_detected": sorted(int(i) for i in m.tags_detected),
    }
    gt = ground_truth_dict(driver)
    if gt is not None:
        snap["ground_truth"] = gt
    if image_path is not None:
        save_annotated_frame(driver, image_path)
    return snap


def save_annotated_frame(driver: Any, path: Path) -> None:
    """Save the camera frame with the detected tags outlined and their axes drawn."""
    import cv2

    from proprio.sensing.vision import detect_tags, tag_pose

    rig = driver.rig()
    frame = driver.capture().image
    bgr = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
    K, dist = rig.camera.matrix(), np.asarray(rig.camera.dist, dtype=float)
    sizes = {
        rig.world_tag.id: rig.world_tag.size_m,
        rig.left.tag.id: rig.left.tag.size_m,
        rig.right.tag.id: rig.right.tag.size_m,
    }
    for tag_id, corners in detect_tags(frame).items():
        pts = np.asarray(corners, dtype=np.float32).reshape(1, 4, 2)
        cv2.aruco.drawDetectedMarkers(bgr, [pts], np.array([[tag_id]]))
        if tag_id in sizes:
            T = tag_pose(corners, sizes[tag_id], K, dist)
            rvec, _ = cv2.Rodrigues(T[:3, :3])
            cv2.drawFrameAxes(bgr, K, dist, rvec, T[:3, 3], sizes[tag_id] * 0.75, 2)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), bgr)
