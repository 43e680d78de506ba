"""The camera frame for the page: the tags outlined, scaled down, as JPEG.

Runs in the server's worker thread, once per new frame a browser asks for,
never in the search loop.  The measurement keeps no tag corners, so the
tags are found again, in the scaled-down frame the page gets (OpenCV's
detector without corner refinement: an outline needs no sub-pixel corners;
about 4 ms per frame with the encoding on the simulated rig's 1280 x 960).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import cv2
import numpy as np

from proprio.sensing.vision import detect_tags

__all__ = [
    "FRAME_JPEG_QUALITY",
    "FRAME_WIDTH_PX",
    "REGION_CANVAS_GREY",
    "TAG_COLORS_BGR",
    "annotated_jpeg",
    "frame_image",
]

#: Width of the frame sent to the page (px); the camera's 1280 px is more than a panel shows.
FRAME_WIDTH_PX = 640
#: JPEG quality of the sent frame (0-100).
FRAME_JPEG_QUALITY = 80
#: Outline colour per tag role (BGR): the feet keep the plots' colours (left blue, right red).
TAG_COLORS_BGR: dict[str, tuple[int, int, int]] = {
    "world": (60, 160, 40),
    "left": (180, 119, 31),
    "right": (40, 39, 214),
    "other": (0, 200, 230),
}
_LINE_PX = 2
#: Grey level of the pixels a region readout did not read (the page shows the regions
#: where they are in the full image, on this background).
REGION_CANVAS_GREY = 40


def frame_image(frame: Any) -> np.ndarray | None:
    """The picture of a captured frame: a full frame's image, or a region readout's
    regions pasted where they are in the full image (the rest grey); None without either."""
    image = getattr(frame, "image", None)
    if image is not None:
        return np.asarray(image)
    regions = getattr(frame, "regions", None)
    if not regions:
        return None
    canvas = np.full((frame.height_px, frame.width_px, 3), REGION_CANVAS_GREY, dtype=np.uint8)
    for region in regions:
        crop = np.asarray(region.image)
        h, w = crop.shape[:2]
        canvas[region.y0 : region.y0 + h, region.x0 : region.x0 + w] = crop[..., :3]
    return canvas


def annotated_jpeg(image: np.ndarray, tag_ids: Mapping[str, int]) -> tuple[bytes, dict[str, Any]]:
    """``image`` (H x W x 3 RGB, or H x W grey) with each detected tag outlined and
    named, at most :data:`FRAME_WIDTH_PX` wide, as JPEG bytes; and what was found
    (``tags``: id -> role, ``width``/``height`` of the JPEG)."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    h, w = img.shape[:2]
    scale = min(1.0, FRAME_WIDTH_PX / float(w))
    if scale < 1.0:
        img = cv2.resize(img, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA)
    tags = detect_tags(img, "none")
    bgr = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR if img.ndim == 2 else cv2.COLOR_RGB2BGR)
    roles = {int(i): role for role, i in tag_ids.items()}
    found: dict[str, str] = {}
    for tag_id, corners in sorted(tags.items()):
        role = roles.get(tag_id, "other")
        found[str(tag_id)] = role
        pts = np.round(np.asarray(corners)).astype(np.int32).reshape(-1, 1, 2)
        color = TAG_COLORS_BGR[role]
        cv2.polylines(bgr, [pts], isClosed=True, color=color, thickness=_LINE_PX)
        x, y = pts[:, 0, 0].min(), pts[:, 0, 1].min()
        label = f"{role} ({tag_id})" if role != "other" else f"tag {tag_id}"
        cv2.putText(
            bgr, label, (int(x), max(12, int(y) - 6)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, color, 1
        )
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, FRAME_JPEG_QUALITY])
    if not ok:
        raise ValueError("the frame could not be encoded as JPEG")
    return buf.tobytes(), {"tags": found, "width": bgr.shape[1], "height": bgr.shape[0]}
