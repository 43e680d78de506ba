"""Camera: AprilTag detection, tag poses and the shoe poses of the paper's Eqs. 3-6.

The camera sees three AprilTags (36h11): the world tag on the bench and one
tag on each shoe.  With their camera-frame poses ``T_cam_worldtag`` (the
paper's T0) and ``T_cam_shoetag`` (Tj), and the tag mounts the rig states
(``M = TagMount.matrix()``, the tag frame in its mount frame), the shoe frame
in the world frame is

    T_world_shoe = (T_cam_worldtag M_world_tag^-1)^-1  T_cam_shoetag  M_shoe_tag^-1

which is the paper's T0^-1 Tj (Eq. 3), corrected for where each tag sits on
its mount.  The floating base is the support shoe's frame with roll and pitch
removed (:func:`floating_base`, Eq. 4), and the feet enter the cost as pose
vectors in it (:func:`pose_in_base`, Eqs. 5-6).

Corners matter most: a shoe tag is small (~35-90 px) and sits 0.125 m ahead
of the shoe origin, so a tenth of a pixel of corner error becomes a
millimetre of shoe position.  OpenCV's corner refinements leave 0.1-0.25 px
of bias, so the default ("edges") refits each tag's corners from lines
fitted to its four outer edges (:func:`refine_corners_edges`).

A frame may also come as regions of interest (a camera's ROI readout:
crops, each with its offset in the full image).  The tags are then detected
in each crop, as in a full frame, and their corners moved back into
full-image pixels before the pose solve, which uses the full image's
intrinsics: a tag seen whole in a crop gives the same corners as in the
full frame (:func:`detect_tags_in_regions`).

Nothing here knows the robot: only the image, the tag sizes and mounts and the
camera intrinsics from the rig.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal, TypeAlias

import cv2
import numpy as np

from proprio.contracts import SIDES, ImageRegion, RigLayout, Side, TagMount
from proprio.sensing.measurement import TagNotSeenError
from proprio.sensing.transforms import invert, pose_vector, yaw_only

__all__ = [
    "APRILTAG_CORNER_OFFSET_PX",
    "CORNER_REFINEMENTS",
    "DEFAULT_CORNER_REFINEMENT",
    "TAG_DICTIONARY",
    "CameraImage",
    "CornerRefinement",
    "FootObservation",
    "detect_tags",
    "detect_tags_in_regions",
    "floating_base",
    "foot_poses",
    "pose_in_base",
    "refine_corners_edges",
    "reprojection_error_px",
    "tag_object_points",
    "tag_pose",
    "to_gray",
]

#: The tag family of every rig (OpenCV's predefined dictionary id).
TAG_DICTIONARY = cv2.aruco.DICT_APRILTAG_36h11

CornerRefinement = Literal["edges", "subpix", "apriltag", "contour", "none"]
#: OpenCV's own refinements.  "edges" detects with "subpix" and then refits
#: the corners with :func:`refine_corners_edges`.
_REFINE_FLAGS: dict[str, int] = {
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "none": cv2.aruco.CORNER_REFINE_NONE,
}
CORNER_REFINEMENTS: tuple[str, ...] = ("edges", *_REFINE_FLAGS)

#: Replicated edge pixels around each region of interest before detection (px).
#: Why: OpenCV's ArUco detector groups a marker's quad with nearby larger
#: quads and drops the whole group when the largest touches the image border;
#: a crop whose edge runs within about half a marker side of a tag makes the
#: outline of the tag's bright surroundings such a quad, and the tag is lost
#: (9 % of tight crops of the synthetic test scenes).  Replicated edges have
#: no outline there; more than the largest threshold window (23 px) suffices.
_REGION_PAD_PX = 32

#: What one camera frame gives the detector: the full RGB image, or the
#: regions of interest read out of it (see :class:`proprio.contracts.ImageRegion`).
CameraImage: TypeAlias = "np.ndarray | Sequence[ImageRegion]"

#: Chosen on synthetic renders (tests/test_vision.py: 0.04 m shoe tags
#: 0.45-0.8 m away, 0.7 px blur, 2 grey levels of noise) and checked on a
#: MuJoCo frame: OpenCV's cornerSubPix is biased ~0.2-0.4 px at marker
#: corners (the inner bits next to a corner spoil its window) and the AprilTag
#: quad fit ~0.1-0.5 px; through the 0.125 m tag mount that is up to 6 mm and
#: 1.6 mm of shoe position.  Fitting lines to the four outer edges and
#: intersecting them gives <= 0.03 px and <= 0.2 mm (0.8 mm with heavy blur).
DEFAULT_CORNER_REFINEMENT: CornerRefinement = "edges"

#: Gaussian blur (px) the AprilTag quad finder applies before segmenting: it
#: suppresses pixel noise, which otherwise makes segmentation ~10x slower and
#: slightly less accurate.  Full resolution (decimate 1) keeps the accuracy.
_APRILTAG_QUAD_SIGMA_PX = 0.8
_APRILTAG_QUAD_DECIMATE = 1.0

#: OpenCV's AprilTag refinement reports corners in the AprilTag library's
#: pixel convention (pixel *centres* at +0.5), not OpenCV's (centres at
#: integers), so its corners come out shifted by +0.5 px in x and y
#: (AprilRobotics/apriltag#121; measured 0.46 px on synthetic renders).
#: This shift is subtracted so that every method returns OpenCV-convention
#: corners for solvePnP.  tests/test_vision.py guards the value.
APRILTAG_CORNER_OFFSET_PX = 0.5

#: cornerSubPix stopping rule: iterate until a corner moves less than this (px).
_SUBPIX_MIN_ACCURACY_PX = 0.01
_SUBPIX_MAX_ITERATIONS = 100

#: Cells across a 36h11 marker including its black border (6 data + 2 border).
_MARKER_CELLS = 8
#: Edge fit: each intensity profile runs across the edge this far each way,
#: at most 0.75 cell (the black border is one cell wide; the edge of a white
#: data bit behind it has the opposite gradient sign and is clipped away) and
#: at most this many pixels.
_EDGE_HALF_WIDTH_CELLS = 0.75
_EDGE_HALF_WIDTH_MAX_PX = 4.0
#: Profile sample spacing across the edge, and profile spacing along it (px).
_EDGE_STEP_ACROSS_PX = 0.25
_EDGE_STEP_ALONG_PX = 0.5
#: Fraction of each edge left out at both ends (the corners, where the
#: neighbouring edge blurs in).
_EDGE_END_MARGIN = 0.12
#: Fits per tag: the second recentres the profiles on the first fit's edges.
_EDGE_ITERATIONS = 2
#: A refit corner that moves more than this from the detector's (px, or
#: cells) is not trusted: the detector's corners are kept for that tag.
_EDGE_MAX_SHIFT_PX = 1.5
_EDGE_MAX_SHIFT_CELLS = 0.5
_EDGE_MIN_PROFILES = 4


@lru_cache(maxsize=len(_REFINE_FLAGS))
def _detector(refinement: str) -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = _REFINE_FLAGS[refinement]
    params.cornerRefinementMinAccuracy = _SUBPIX_MIN_ACCURACY_PX
    params.cornerRefinementMaxIterations = _SUBPIX_MAX_ITERATIONS
    params.aprilTagQuadSigma = _APRILTAG_QUAD_SIGMA_PX
    params.aprilTagQuadDecimate = _APRILTAG_QUAD_DECIMATE
    dictionary = cv2.aruco.getPredefinedDictionary(TAG_DICTIONARY)
    return cv2.aruco.ArucoDetector(dictionary, params)


def to_gray(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` uint8 grayscale of an RGB ``(H, W, 3)`` (or already gray) uint8 image."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got dtype {img.dtype}")
    if img.ndim == 2:
        return img
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    if img.ndim == 3 and img.shape[2] == 1:
        return img[:, :, 0]
    raise ValueError(f"image must be (H, W, 3) RGB or (H, W) gray, got shape {img.shape}")


def _fit_edges(
    gray: np.ndarray, quad: np.ndarray, half_px: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """Lines ``n_k . x = d_k`` through the dark-to-light edges near a quad's 4 sides, or None.

    Side k runs from corner k to corner k+1.  Each profile across an edge is
    sampled with bilinear interpolation and the edge sits at the centroid of
    its (positive, inside-to-outside) gradient: unbiased for a symmetric blur
    and for pixel integration.  The line is the weighted least-squares fit
    through those edge points (its normal the direction of least spread).
    All four sides are sampled in one pass; returns ``(normals (4, 2),
    d (4,))``, or None when a side is too short or has too few profiles.
    """
    a = quad
    b = np.roll(quad, -1, axis=0)
    length = np.linalg.norm(b - a, axis=1)
    if np.any(length < 2.0):
        return None
    u = (b - a) / length[:, None]
    n = np.column_stack([-u[:, 1], u[:, 0]])
    inward = np.einsum("ki,ki->k", n, (a + b) / 2.0 - quad.mean(axis=0)) < 0.0
    n[inward] = -n[inward]  # outward: from the black border into the white quiet zone
    # profiles along each side (ragged: padded to the longest, masked), x and y apart
    first = _EDGE_END_MARGIN * length
    count = np.ceil(((1.0 - _EDGE_END_MARGIN) * length - first) / _EDGE_STEP_ALONG_PX)
    count = np.maximum(count, 0).astype(int)
    steps = np.arange(int(count.max()))
    along = first[:, None] + steps[None, :] * _EDGE_STEP_ALONG_PX  # (4, L)
    valid = steps[None, :] < count[:, None]
    across = np.arange(-half_px, half_px + 1e-9, _EDGE_STEP_ACROSS_PX)  # (A,)
    on_x = a[:, 0:1] + along * u[:, 0:1]  # (4, L): the profiles' centres on the side
    on_y = a[:, 1:2] + along * u[:, 1:2]
    map_x = on_x[:, :, None] + across[None, None, :] * n[:, 0, None, None]  # (4, L, A)
    map_y = on_y[:, :, None] + across[None, None, :] * n[:, 1, None, None]
    k, L, A = map_x.shape
    prof = cv2.remap(
        gray,
        map_x.reshape(k * L, A).astype(np.float32),
        map_y.reshape(k * L, A).astype(np.float32),
        cv2.INTER_LINEAR,
    ).reshape(k, L, A)
    grad = np.clip(np.diff(prof, axis=2), 0.0, None)
    weight = grad.sum(axis=2)
    ok = valid & (weight > 1e-3)
    if np.any(ok.sum(axis=1) < _EDGE_MIN_PROFILES):
        return None
    w = np.where(ok, weight, 0.0)
    mid = (across[:-1] + across[1:]) / 2.0
    offset = np.where(ok, (grad @ mid) / np.where(ok, weight, 1.0), 0.0)
    edge_x = on_x + offset * n[:, 0:1]
    edge_y = on_y + offset * n[:, 1:2]
    w_sum = w.sum(axis=1)
    mean = np.column_stack([(w * edge_x).sum(axis=1), (w * edge_y).sum(axis=1)]) / w_sum[:, None]
    dx = edge_x - mean[:, 0:1]
    dy = edge_y - mean[:, 1:2]
    sxy = (w * dx * dy).sum(axis=1)
    scatter = np.empty((k, 2, 2))
    scatter[:, 0, 0] = (w * dx * dx).sum(axis=1)
    scatter[:, 0, 1] = scatter[:, 1, 0] = sxy
    scatter[:, 1, 1] = (w * dy * dy).sum(axis=1)
    normal = np.linalg.eigh(scatter)[1][:, :, 0]  # least-spread direction
    return normal, np.einsum("ki,ki->k", normal, mean)


def refine_corners_edges(gray: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Refit a tag's 4 corners as intersections of lines fitted to its outer edges.

    Needs corners within about half a cell of the truth (any detector gives
    that) and the usual white quiet zone around the tag.  Edges are straight
    under a pinhole camera; lens distortion over one tag is negligible.  If a
    fit fails or moves a corner implausibly far, the input corners are
    returned unchanged.  Corner k joins edges k-1 and k: it solves
    ``[n_{k-1}; n_k] x = [d_{k-1}; d_k]``.
    """
    g = np.asarray(gray, dtype=np.float32)
    c0 = np.asarray(corners, dtype=float).reshape(4, 2)
    side = float(np.linalg.norm(c0 - np.roll(c0, -1, axis=0), axis=1).min())
    cell = side / _MARKER_CELLS
    half_px = min(_EDGE_HALF_WIDTH_MAX_PX, _EDGE_HALF_WIDTH_CELLS * cell)
    if half_px < 2.0 * _EDGE_STEP_ACROSS_PX:
        return c0
    c = c0
    for _ in range(_EDGE_ITERATIONS):
        lines = _fit_edges(g, c, half_px)
        if lines is None:
            return c0
        normal, d = lines
        A = np.stack([np.roll(normal, 1, axis=0), normal], axis=1)  # (4, 2, 2)
        if np.any(np.abs(np.linalg.det(A)) < 1e-6):
            return c0
        c = np.linalg.solve(A, np.column_stack([np.roll(d, 1), d])[..., None])[..., 0]
    max_shift = max(_EDGE_MAX_SHIFT_PX, _EDGE_MAX_SHIFT_CELLS * cell)
    if not np.all(np.isfinite(c)) or np.linalg.norm(c - c0, axis=1).max() > max_shift:
        return c0
    return c


def detect_tags(
    image: np.ndarray, refinement: CornerRefinement = DEFAULT_CORNER_REFINEMENT
) -> dict[int, np.ndarray]:
    """Detect 36h11 tags: id -> ``(4, 2)`` sub-pixel corners (OpenCV pixel convention).

    Corners are in OpenCV's order (the tag image's top-left, top-right,
    bottom-right, bottom-left).  If one id is seen twice (a reflection, a
    spare tag lying around) the larger detection is kept, since the rig's
    tags are the closest and largest in view.
    """
    if refinement not in CORNER_REFINEMENTS:
        raise ValueError(
            f"unknown corner refinement {refinement!r}; choose one of {CORNER_REFINEMENTS}"
        )
    gray = to_gray(image)
    opencv_method = "subpix" if refinement == "edges" else refinement
    corners, ids, _rejected = _detector(opencv_method).detectMarkers(gray)
    found: dict[int, np.ndarray] = {}
    if ids is None:
        return found
    for tag_id, c in zip(ids.ravel().tolist(), corners, strict=True):
        c = np.asarray(c, dtype=float).reshape(4, 2)
        if tag_id in found and _perimeter(found[tag_id]) >= _perimeter(c):
            continue
        found[int(tag_id)] = c
    gray_f = gray.astype(np.float32) if refinement == "edges" else gray
    for tag_id, c in found.items():
        if refinement == "apriltag":
            found[tag_id] = c - APRILTAG_CORNER_OFFSET_PX
        elif refinement == "edges":
            found[tag_id] = refine_corners_edges(gray_f, c)
    return found


def detect_tags_in_regions(
    regions: Sequence[ImageRegion], refinement: CornerRefinement = DEFAULT_CORNER_REFINEMENT
) -> dict[int, np.ndarray]:
    """Detect 36h11 tags in regions of one frame: id -> ``(4, 2)`` full-image corners.

    Each crop is searched as :func:`detect_tags` searches a full image, and
    a crop pixel ``(u, v)`` is full-image pixel ``(u + x0, v + y0)``: with
    OpenCV's convention (pixel centres at integers) the corners move by the
    offset exactly.  Only tags seen whole inside a crop are found, so a crop
    needs the tag's white quiet zone and a few pixels more around it (the
    detector's result depends on the pixels within about 12 px of the
    marker).  Each crop is first padded by _REGION_PAD_PX replicated edge
    pixels, so that its edge is no image border to the detector.  A tag seen
    in two overlapping crops keeps the larger detection.
    """
    found: dict[int, np.ndarray] = {}
    for region in regions:
        x0, y0 = int(region.x0), int(region.y0)
        if x0 != region.x0 or y0 != region.y0 or x0 < 0 or y0 < 0:
            raise ValueError(
                f"region offsets must be non-negative integers, got ({region.x0}, {region.y0})"
            )
        pad = _REGION_PAD_PX
        padded = cv2.copyMakeBorder(to_gray(region.image), pad, pad, pad, pad, cv2.BORDER_REPLICATE)
        for tag_id, c in detect_tags(padded, refinement).items():
            c = c + np.array([x0 - pad, y0 - pad], dtype=float)
            if tag_id in found and _perimeter(found[tag_id]) >= _perimeter(c):
                continue
            found[tag_id] = c
    return found


def _detect(image: CameraImage, refinement: CornerRefinement) -> dict[int, np.ndarray]:
    """Tags of a full image (an array) or of the regions of one frame (a sequence)."""
    if isinstance(image, np.ndarray):
        return detect_tags(image, refinement)
    return detect_tags_in_regions(image, refinement)


def _perimeter(c: np.ndarray) -> float:
    return float(np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1).sum())


def tag_object_points(size_m: float) -> np.ndarray:
    """The 4 tag corners in the tag frame, in OpenCV's ``SOLVEPNP_IPPE_SQUARE`` order."""
    h = size_m / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def _camera(K: np.ndarray, dist: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    K = np.asarray(K, dtype=float)
    if K.shape != (3, 3):
        raise ValueError(f"camera matrix K must be 3x3, got {K.shape}")
    d = np.zeros(5) if dist is None else np.asarray(dist, dtype=float).ravel()
    return K, d


def tag_pose(
    corners: np.ndarray,
    size_m: float,
    K: np.ndarray,
    dist: np.ndarray | None = None,
    *,
    refine: bool = True,
) -> np.ndarray:
    """4x4 ``T_cam_tag`` from one tag's ``(4, 2)`` corners.

    IPPE-square gives the planar pose in closed form (picking the lower
    reprojection error of its two solutions); ``refine`` then polishes it
    with Levenberg-Marquardt on the reprojection error.
    """
    img_pts = np.asarray(corners, dtype=float).reshape(-1, 2)
    if img_pts.shape != (4, 2):
        raise ValueError(f"corners must have shape (4, 2), got {np.shape(corners)}")
    if not size_m > 0.0:
        raise ValueError(f"tag size must be positive, got {size_m}")
    K, d = _camera(K, dist)
    obj = tag_object_points(size_m)
    ok, rvec, tvec = cv2.solvePnP(obj, img_pts, K, d, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        raise ValueError(f"solvePnP failed for corners {img_pts.tolist()}")
    if refine:
        rvec, tvec = cv2.solvePnPRefineLM(obj, img_pts, K, d, rvec, tvec)
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.ravel()
    return T


def reprojection_error_px(
    T_cam_tag: np.ndarray,
    corners: np.ndarray,
    size_m: float,
    K: np.ndarray,
    dist: np.ndarray | None = None,
) -> float:
    """RMS distance (px) between detected corners and the tag model reprojected at ``T_cam_tag``."""
    K, d = _camera(K, dist)
    rvec = cv2.Rodrigues(np.asarray(T_cam_tag[:3, :3], dtype=float))[0]
    proj, _ = cv2.projectPoints(tag_object_points(size_m), rvec, T_cam_tag[:3, 3], K, d)
    err = proj.reshape(4, 2) - np.asarray(corners, dtype=float).reshape(4, 2)
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


@dataclass(frozen=True)
class FootObservation:
    """What one camera frame says about the feet.

    - ``feet_world``: side -> 4x4 shoe-frame pose in the world(-tag) frame.
    - ``T_cam_world``: 4x4 world frame in the camera frame.
    - ``tags_detected``: every tag id seen, sorted (also non-rig tags).
    - ``reprojection_px``: "world"/"left"/"right" -> RMS corner reprojection
      error of that tag's pose (a quality indicator; well under 1 px normally).
    """

    feet_world: dict[Side, np.ndarray]
    T_cam_world: np.ndarray
    tags_detected: tuple[int, ...]
    reprojection_px: dict[str, float] = field(default_factory=dict)


def _mount_pose_cam(
    name: str,
    mount: TagMount,
    tags: dict[int, np.ndarray],
    K: np.ndarray,
    dist: np.ndarray,
    quality: dict[str, float],
) -> np.ndarray:
    """Pose in the camera frame of the frame a tag is mounted on (T_cam_tag M^-1)."""
    if mount.id not in tags:
        raise TagNotSeenError(name, mount.id, tuple(sorted(tags)))
    T_cam_tag = tag_pose(tags[mount.id], mount.size_m, K, dist)
    quality[name] = reprojection_error_px(T_cam_tag, tags[mount.id], mount.size_m, K, dist)
    return T_cam_tag @ invert(mount.matrix())


def foot_poses(
    image: CameraImage,
    rig: RigLayout,
    refinement: CornerRefinement = DEFAULT_CORNER_REFINEMENT,
) -> FootObservation:
    """Both shoes' poses in the world frame from one RGB image (or its regions of interest).

    Raises :class:`TagNotSeenError` naming the first missing tag (world, then
    left, then right) and listing the ids that were seen.
    """
    tags = _detect(image, refinement)
    K, dist = _camera(rig.camera.matrix(), np.asarray(rig.camera.dist))
    quality: dict[str, float] = {}
    T_cam_world = _mount_pose_cam("world", rig.world_tag, tags, K, dist, quality)
    T_world_cam = invert(T_cam_world)
    feet: dict[Side, np.ndarray] = {}
    for side in SIDES:
        T_cam_shoe = _mount_pose_cam(side, rig.shoe(side).tag, tags, K, dist, quality)
        feet[side] = T_world_cam @ T_cam_shoe
    return FootObservation(
        feet_world=feet,
        T_cam_world=T_cam_world,
        tags_detected=tuple(sorted(tags)),
        reprojection_px=quality,
    )


def floating_base(T_world_support: np.ndarray) -> np.ndarray:
    """The floating base (Eq. 4): the support shoe's frame with roll and pitch removed."""
    T = np.asarray(T_world_support, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"support pose must be 4x4, got {T.shape}")
    return yaw_only(T)


def pose_in_base(T_world_base: np.ndarray, T_world_shoe: np.ndarray) -> np.ndarray:
    """``[x, y, z, alpha, beta, gamma]`` of a shoe in the floating base (Eqs. 5-6)."""
    Tb = np.asarray(T_world_base, dtype=float)
    Ts = np.asarray(T_world_shoe, dtype=float)
    if Tb.shape != (4, 4) or Ts.shape != (4, 4):
        raise ValueError(f"poses must be 4x4, got {Tb.shape} and {Ts.shape}")
    return pose_vector(invert(Tb) @ Ts)
