"""Check the simulated camera against the simulator's truth (tests and tuning only).

This is the driver's self-test of its rendering conventions, independent of
the controller's own vision code in ``sensing/``: detect the three AprilTags
with OpenCV's ArUco module, estimate each pose with ``SOLVEPNP_IPPE_SQUARE``
and compare the foot poses recovered through T0^-1 Tj and the tag mount with
the ground-truth shoe poses.  A texture flip, a wrong principal point or a
wrong field of view shows up here as a large error.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from proprio.contracts import RigLayout, Side
from proprio.sensing.transforms import invert

__all__ = ["PoseError", "detect_tag_poses", "foot_poses_from_image", "pose_error"]


def _detector() -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 4
    params.cornerRefinementMaxIterations = 60
    params.cornerRefinementMinAccuracy = 0.005
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    return cv2.aruco.ArucoDetector(dictionary, params)


def detect_tag_poses(image_rgb: np.ndarray, rig: RigLayout) -> dict[int, np.ndarray]:
    """Tag id -> 4x4 pose of the tag frame in the camera frame (OpenCV axes)."""
    gray = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2GRAY)
    corners, ids, _ = _detector().detectMarkers(gray)
    sizes = {
        rig.world_tag.id: rig.world_tag.size_m,
        rig.left.tag.id: rig.left.tag.size_m,
        rig.right.tag.id: rig.right.tag.size_m,
    }
    K = rig.camera.matrix()
    dist = np.asarray(rig.camera.dist, float)
    out: dict[int, np.ndarray] = {}
    if ids is None:
        return out
    for c, i in zip(corners, ids.ravel(), strict=True):
        tag_id = int(i)
        if tag_id not in sizes:
            continue
        h = 0.5 * sizes[tag_id]
        obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)
        ok, rvec, tvec = cv2.solvePnP(
            obj, c.reshape(4, 2).astype(np.float64), K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
        if not ok:
            continue
        T = np.eye(4)
        T[:3, :3] = cv2.Rodrigues(rvec)[0]
        T[:3, 3] = tvec.ravel()
        out[tag_id] = T
    return out


def foot_poses_from_image(image_rgb: np.ndarray, rig: RigLayout) -> dict[Side, np.ndarray]:
    """Shoe frames in the world-tag frame from one image (sides whose tag was seen)."""
    poses = detect_tag_poses(image_rgb, rig)
    if rig.world_tag.id not in poses:
        return {}
    # world frame -> camera: T_cam_world = T_cam_tag0 * (T_world_tag0)^-1
    T_cam_world = poses[rig.world_tag.id] @ invert(rig.world_tag.matrix())
    out: dict[Side, np.ndarray] = {}
    for side in ("left", "right"):
        tag = rig.shoe(side).tag
        if tag.id in poses:
            out[side] = invert(T_cam_world) @ poses[tag.id] @ invert(tag.matrix())
    return out


@dataclass(frozen=True)
class PoseError:
    """Translation (m) and rotation (rad) error of an estimated pose."""

    translation_m: float
    rotation_rad: float


def pose_error(T_est: np.ndarray, T_true: np.ndarray) -> PoseError:
    dT = invert(T_true) @ T_est
    cos = np.clip(0.5 * (np.trace(dT[:3, :3]) - 1.0), -1.0, 1.0)
    return PoseError(float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3])), float(np.arccos(cos)))
