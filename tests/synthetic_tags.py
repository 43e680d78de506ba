"""Synthetic camera images of AprilTags with exactly known poses (no simulator).

Each tag is an ``cv2.aruco.generateImageMarker`` image with a white quiet zone,
mapped onto its plane by the exact plane-to-image homography and drawn with
``cv2.warpPerspective`` into a supersampled canvas, which is then box-filtered
down to the camera resolution (anti-aliased edges, as a real lens and sensor
give).  Optional blur and Gaussian pixel noise make the corners realistically
imperfect.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from proprio.contracts import RigLayout, Side
from proprio.sensing.transforms import invert, pose_matrix

__all__ = ["TagInScene", "look_at", "render_rig", "render_tags"]

#: Cells across a 36h11 marker including its 1-cell black border.
_MARKER_CELLS = 8
#: White margin drawn around each marker, in marker cells.
_QUIET_ZONE_CELLS = 2
#: Smallest source marker resolution, pixels per cell.
_MIN_SOURCE_CELL_PX = 4


@dataclass(frozen=True)
class TagInScene:
    tag_id: int
    size_m: float
    T_world_tag: np.ndarray


def look_at(eye: Sequence[float], target: Sequence[float]) -> np.ndarray:
    """T_world_cam of a camera at ``eye`` looking at ``target`` (OpenCV axes, world z up)."""
    eye_v, target_v = np.asarray(eye, float), np.asarray(target, float)
    z = target_v - eye_v
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye_v
    return T


def _marker_source(tag_id: int, cell_px: int) -> tuple[np.ndarray, float, float]:
    """Marker image with quiet zone, its padding and marker side (source px)."""
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    side = _MARKER_CELLS * cell_px
    marker = cv2.aruco.generateImageMarker(dictionary, tag_id, side, borderBits=1)
    pad = _QUIET_ZONE_CELLS * cell_px
    src = cv2.copyMakeBorder(marker, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    return src, float(pad), float(side)


def render_tags(
    K: np.ndarray,
    T_world_cam: np.ndarray,
    tags: Sequence[TagInScene],
    width: int = 1280,
    height: int = 960,
    *,
    supersample: int = 4,
    blur_sigma_px: float = 0.0,
    noise_sigma: float = 0.0,
    background: int = 110,
    seed: int = 0,
) -> np.ndarray:
    """RGB uint8 image of ``tags`` seen by a pinhole camera (pixel centres at integers).

    Each tag is drawn at ``supersample`` x the resolution and box-filtered down.
    """
    s = supersample
    K_hi = np.array(K, dtype=float)
    K_hi[:2, :] *= s
    # A low-res pixel i covers hi-res pixels s*i .. s*i+s-1: its centre is s*i + (s-1)/2.
    K_hi[0, 2] = s * K[0, 2] + (s - 1) / 2.0
    K_hi[1, 2] = s * K[1, 2] + (s - 1) / 2.0
    img = np.full((height, width), float(background), dtype=np.float32)
    T_cam_world = invert(T_world_cam)
    for tag in tags:
        L = tag.size_m
        T = T_cam_world @ tag.T_world_tag
        if T[2, 2] >= 0.0:
            raise ValueError(f"tag {tag.tag_id} faces away from the camera")
        # Source resolution ~ the tag's on-canvas resolution: a warp that shrinks the
        # source a lot samples it point-wise and snaps edges to canvas pixels.
        corners_cam = (
            T[:3, :3]
            @ np.array(
                [[-L / 2, L / 2, 0], [L / 2, L / 2, 0], [L / 2, -L / 2, 0], [-L / 2, -L / 2, 0]]
            ).T
            + T[:3, 3:4]
        )
        uv = (K_hi @ corners_cam)[:2] / corners_cam[2]
        side_px = float(np.linalg.norm(uv - np.roll(uv, 1, axis=1), axis=0).min())
        cell_px = max(_MIN_SOURCE_CELL_PX, int(np.ceil(side_px / _MARKER_CELLS)))
        src, pad, side = _marker_source(tag.tag_id, cell_px)
        # source pixel (centres at integers) -> tag plane metres
        A = np.array(
            [
                [L / side, 0.0, -L / 2 + (0.5 - pad) * L / side],
                [0.0, -L / side, L / 2 - (0.5 - pad) * L / side],
                [0.0, 0.0, 1.0],
            ]
        )
        plane_to_img = K_hi @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])
        H = plane_to_img @ A
        # Supersample only the tag's bounding box, aligned to whole output pixels,
        # and composite it (premultiplied by its coverage) into the output image.
        n = src.shape[0]
        outline = np.array([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]])
        box = cv2.perspectiveTransform(outline[None], H)[0]
        lo_x0, lo_y0 = np.maximum(np.floor(box.min(axis=0) / s).astype(int) - 1, 0)
        lo_x1 = min(int(np.ceil(box[:, 0].max() / s)) + 1, width)
        lo_y1 = min(int(np.ceil(box[:, 1].max() / s)) + 1, height)
        if lo_x1 <= lo_x0 or lo_y1 <= lo_y0:
            continue
        shift = np.array([[1.0, 0.0, -s * lo_x0], [0.0, 1.0, -s * lo_y0], [0.0, 0.0, 1.0]])
        size_hi = (s * (lo_x1 - lo_x0), s * (lo_y1 - lo_y0))
        size_lo = (lo_x1 - lo_x0, lo_y1 - lo_y0)
        warped = cv2.warpPerspective(
            src.astype(np.float32), shift @ H, size_hi, flags=cv2.INTER_LINEAR
        )
        mask = cv2.warpPerspective(
            np.ones_like(src, dtype=np.float32), shift @ H, size_hi, flags=cv2.INTER_LINEAR
        )
        warped_lo = cv2.resize(warped, size_lo, interpolation=cv2.INTER_AREA)
        mask_lo = cv2.resize(mask, size_lo, interpolation=cv2.INTER_AREA)
        roi = img[lo_y0:lo_y1, lo_x0:lo_x1]
        img[lo_y0:lo_y1, lo_x0:lo_x1] = roi * (1.0 - mask_lo) + warped_lo
    if blur_sigma_px > 0.0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px)
    if noise_sigma > 0.0:
        img = img + np.random.default_rng(seed).normal(0.0, noise_sigma, img.shape)
    gray = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return np.repeat(gray[:, :, None], 3, axis=2)


def render_rig(
    rig: RigLayout,
    feet_world: dict[Side, np.ndarray],
    T_world_cam: np.ndarray,
    *,
    T_world_worldtag: np.ndarray | None = None,
    omit: Sequence[str] = (),
    **kwargs: float,
) -> np.ndarray:
    """Image of the rig's three tags with the shoes at ``feet_world`` (4x4 each).

    The world frame *is* the world tag's mount frame, so by default the world
    tag sits at ``rig.world_tag.matrix()``.  ``omit`` names tags to leave out
    ("world", "left", "right").
    """
    tags = []
    if "world" not in omit:
        M = rig.world_tag.matrix() if T_world_worldtag is None else T_world_worldtag
        tags.append(TagInScene(rig.world_tag.id, rig.world_tag.size_m, M))
    for side, T_world_shoe in feet_world.items():
        if side in omit:
            continue
        mount = rig.shoe(side).tag
        tags.append(TagInScene(mount.id, mount.size_m, T_world_shoe @ mount.matrix()))
    cam = rig.camera
    return render_tags(cam.matrix(), T_world_cam, tags, cam.width_px, cam.height_px, **kwargs)


def shoe_pose(x: float, y: float, z: float = 0.0, rpy_deg: Sequence[float] = (0, 0, 0)):
    """Convenience 4x4 shoe pose from metres and degrees."""
    return pose_matrix(np.array([x, y, z]), np.radians(np.asarray(rpy_deg, float)))
