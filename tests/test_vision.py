"""Vision: tag detection and poses on synthetic images with exactly known geometry."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_tags import look_at, render_rig, shoe_pose

from proprio.contracts import ImageRegion, RigLayout
from proprio.sensing.measurement import SensingError, TagNotSeenError
from proprio.sensing.rig import default_rig
from proprio.sensing.transforms import (
    euler_zyx_from_matrix,
    invert,
    matrix_from_euler_zyx,
    pose_matrix,
    pose_vector,
    rot_z,
    transform_points,
)
from proprio.sensing.vision import (
    APRILTAG_CORNER_OFFSET_PX,
    DEFAULT_CORNER_REFINEMENT,
    detect_tags,
    detect_tags_in_regions,
    floating_base,
    foot_poses,
    pose_in_base,
    refine_corners_edges,
    tag_object_points,
    tag_pose,
    to_gray,
)

#: Shoe tag edge (m) the tests pin: the brief's small 0.04 m tags are the
#: hard case, whatever the shipped rig file uses.
SHOE_TAG_SIZE_M = 0.04


def _rig_with_shoe_tags(size_m: float) -> RigLayout:
    rig = default_rig()
    shoes = {
        side: rig.shoe(side).model_copy(
            update={"tag": rig.shoe(side).tag.model_copy(update={"size_m": size_m})}
        )
        for side in ("left", "right")
    }
    return rig.model_copy(update=shoes)


RIG = _rig_with_shoe_tags(SHOE_TAG_SIZE_M)
K = RIG.camera.matrix()

#: Shoe poses: flat double support, and one foot lifted and tilted; the "sim"
#: ones sit where the simulated rig puts the robot relative to its world tag.
FEET = {
    "flat": {"left": shoe_pose(0.20, 0.05), "right": shoe_pose(0.20, -0.05)},
    "lifted": {
        "left": shoe_pose(0.25, 0.06, 0.03, (3.0, -4.0, 5.0)),
        "right": shoe_pose(0.19, -0.05, 0.0, (0.0, 0.0, -3.0)),
    },
    "sim_flat": {"left": shoe_pose(-0.22, -0.15), "right": shoe_pose(-0.22, -0.25)},
    "sim_lifted": {
        "left": shoe_pose(-0.16, -0.14, 0.025, (-3.0, 4.0, 3.0)),
        "right": shoe_pose(-0.22, -0.25, 0.0, (0.0, 0.0, 2.0)),
    },
}
#: (camera eye, camera target, feet): cameras 0.45-0.8 m from the tags,
#: looking down ~35-55 degrees; "sim" mimics the simulated rig's camera.
SCENES = {
    f"{cam}/{feet}": (eye, target, feet)
    for cam, (eye, target, feet_names) in {
        "front": ((0.60, 0.00, 0.42), (0.16, 0.0, 0.0), ("flat", "lifted")),
        "front_left": ((0.55, 0.15, 0.45), (0.16, 0.0, 0.0), ("flat", "lifted")),
        "front_right_low": ((0.50, -0.15, 0.35), (0.16, 0.03, 0.0), ("flat", "lifted")),
        "behind": ((-0.30, 0.10, 0.45), (0.20, 0.0, 0.0), ("flat", "lifted")),
        "sim": ((0.56, -0.14, 0.50), (0.04, -0.13, 0.0), ("sim_flat", "sim_lifted")),
    }.items()
    for feet in feet_names
}
#: Realistic image imperfections: lens blur (px) and sensor noise (grey levels).
IMAGING = {"blur_sigma_px": 0.7, "noise_sigma": 2.0}
DEGRADED_IMAGING = {"blur_sigma_px": 1.2, "noise_sigma": 4.0}
#: Every tag corner lies at least this far inside the image (px) in every scene.
IN_VIEW_MARGIN_PX = 10.0

POSITION_TOL_M = 1.0e-3
ANGLE_TOL_DEG = 0.5


def _scene(name: str, seed: int = 0, **kw):
    eye, target, feet = SCENES[name]
    T_world_cam = look_at(eye, target)
    image = render_rig(RIG, FEET[feet], T_world_cam, seed=seed, **{**IMAGING, **kw})
    return image, T_world_cam, FEET[feet]


def _true_corners(T_world_cam: np.ndarray, size_m: float, T_world_tag: np.ndarray) -> np.ndarray:
    pts = transform_points(invert(T_world_cam) @ T_world_tag, tag_object_points(size_m))
    return (pts[:, :2] / pts[:, 2:]) @ np.diag([K[0, 0], K[1, 1]]) + K[:2, 2]


def _pose_error(T_true: np.ndarray, T_est: np.ndarray) -> tuple[float, float]:
    """(position error m, rotation angle error deg)."""
    d = invert(T_true) @ T_est
    cos = np.clip((np.trace(d[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3])), float(np.degrees(np.arccos(cos)))


def _rig_tags(feet):
    """(mount, T_world_tag) of the three rig tags for shoe poses ``feet``."""
    yield RIG.world_tag, RIG.world_tag.matrix()
    for side, T_world_shoe in feet.items():
        mount = RIG.shoe(side).tag
        yield mount, T_world_shoe @ mount.matrix()


@pytest.fixture(scope="module")
def scenes():
    out = {}
    for i, name in enumerate(SCENES):
        image, T_world_cam, feet = out[name] = _scene(name, seed=i)
        for mount, T_world_tag in _rig_tags(feet):  # the scenes themselves must be sound
            uv = _true_corners(T_world_cam, mount.size_m, T_world_tag)
            size = np.array(image.shape[1::-1]) - 1
            assert np.all((uv > IN_VIEW_MARGIN_PX) & (uv < size - IN_VIEW_MARGIN_PX)), name
    return out


def _corner_errors(scenes, refinement: str) -> np.ndarray:
    """Signed (n, 2) corner errors (px) of every rig tag in every scene."""
    errs = []
    for image, T_world_cam, feet in scenes.values():
        tags = detect_tags(image, refinement)  # type: ignore[arg-type]
        for mount, T_world_tag in _rig_tags(feet):
            assert mount.id in tags, f"{refinement} missed tag {mount.id}"
            errs.append(tags[mount.id] - _true_corners(T_world_cam, mount.size_m, T_world_tag))
    return np.vstack(errs)


# --- tag poses -----------------------------------------------------------------


def test_tag_object_points_follow_opencv_ippe_square_order():
    L = 0.04
    np.testing.assert_allclose(
        tag_object_points(L),
        [[-0.02, 0.02, 0], [0.02, 0.02, 0], [0.02, -0.02, 0], [-0.02, -0.02, 0]],
    )


def test_tag_pose_recovers_exact_pose_from_exact_corners():
    T_cam_tag = pose_matrix(np.array([0.03, -0.02, 0.5]), np.radians([150.0, 10.0, 25.0]))
    pts = transform_points(T_cam_tag, tag_object_points(0.04))
    corners = (pts[:, :2] / pts[:, 2:]) @ np.diag([K[0, 0], K[1, 1]]) + K[:2, 2]
    for refine in (False, True):
        T = tag_pose(corners, 0.04, K, np.zeros(5), refine=refine)
        np.testing.assert_allclose(T, T_cam_tag, atol=1e-8)


def test_tag_pose_rejects_bad_input():
    with pytest.raises(ValueError, match=r"corners must have shape \(4, 2\)"):
        tag_pose(np.zeros((3, 2)), 0.04, K)
    with pytest.raises(ValueError, match="tag size must be positive"):
        tag_pose(np.zeros((4, 2)), 0.0, K)
    with pytest.raises(ValueError, match="3x3"):
        tag_pose(np.zeros((4, 2)), 0.04, np.eye(4))


# --- detection -------------------------------------------------------------------


def test_detect_tags_finds_the_three_rig_tags(scenes):
    image = scenes["front/flat"][0]
    tags = detect_tags(image)
    assert set(tags) == set(RIG.tag_ids().values())
    assert all(c.shape == (4, 2) for c in tags.values())


def test_detect_tags_on_empty_image_and_grayscale_input():
    assert detect_tags(np.full((480, 640, 3), 128, np.uint8)) == {}
    assert to_gray(np.zeros((4, 5), np.uint8)).shape == (4, 5)
    assert to_gray(np.zeros((4, 5, 3), np.uint8)).shape == (4, 5)
    with pytest.raises(ValueError, match="uint8"):
        to_gray(np.zeros((4, 5, 3), np.float32))
    with pytest.raises(ValueError, match="RGB"):
        to_gray(np.zeros((4, 5, 4), np.uint8))
    with pytest.raises(ValueError, match="unknown corner refinement"):
        detect_tags(np.zeros((4, 5), np.uint8), "magic")  # type: ignore[arg-type]


def test_apriltag_refinement_offset_is_corrected(scenes):
    """Guards APRILTAG_CORNER_OFFSET_PX: corrected corners must be unbiased."""
    err = _corner_errors(scenes, "apriltag")
    assert np.all(np.abs(err.mean(axis=0)) < 0.1), (err.mean(axis=0), APRILTAG_CORNER_OFFSET_PX)


def test_default_refinement_is_the_most_accurate(scenes):
    """The default must beat OpenCV's refinements on corner accuracy (re-check on updates)."""
    mean_err = {
        method: float(np.linalg.norm(_corner_errors(scenes, method), axis=1).mean())
        for method in ("edges", "subpix", "apriltag")
    }
    assert min(mean_err, key=mean_err.get) == DEFAULT_CORNER_REFINEMENT, mean_err
    assert mean_err[DEFAULT_CORNER_REFINEMENT] < 0.05, mean_err


def test_edge_refinement_recovers_perturbed_corners_and_falls_back_safely(scenes):
    image, T_world_cam, _ = scenes["front/flat"]
    truth = _true_corners(T_world_cam, RIG.world_tag.size_m, RIG.world_tag.matrix())
    offsets = np.random.default_rng(3).uniform(-0.6, 0.6, (4, 2))
    refined = refine_corners_edges(to_gray(image), truth + offsets)
    assert np.linalg.norm(refined - truth, axis=1).max() < 0.05
    # nothing to fit on a blank image: the input comes back unchanged
    blank = np.full(image.shape[:2], 120, np.uint8)
    np.testing.assert_array_equal(refine_corners_edges(blank, truth + offsets), truth + offsets)


def _regions_around_tags(scene, margin_px: float) -> list[ImageRegion]:
    """One crop per rig tag: its true corners' bounding box grown by ``margin_px``."""
    image, T_world_cam, feet = scene
    regions = []
    for mount, T_world_tag in _rig_tags(feet):
        uv = _true_corners(T_world_cam, mount.size_m, T_world_tag)
        x0, y0 = np.floor(uv.min(axis=0) - margin_px).astype(int)
        x1, y1 = np.ceil(uv.max(axis=0) + margin_px).astype(int)
        regions.append(ImageRegion(x0=int(x0), y0=int(y0), image=image[y0:y1, x0:x1].copy()))
    return regions


#: Corners found in a crop agree with the full image's to this (px): the
#: detector's first guess may differ by a pixel, and the edge fit started
#: from it lands within a few ten-thousandths of a pixel of the same lines.
REGION_CORNER_TOL_PX = 1e-3


@pytest.mark.parametrize("scene", ["front/flat", "sim/sim_lifted"])
def test_tags_in_regions_have_the_full_image_corners(scenes, scene):
    """A tag with its quiet zone and a margin inside a crop: the same corners, moved back."""
    full = detect_tags(scenes[scene][0])
    regions = _regions_around_tags(scenes[scene], margin_px=24.0)
    assert all(r.image.shape[0] < 200 and r.image.shape[1] < 200 for r in regions)
    in_regions = detect_tags_in_regions(regions)
    assert set(in_regions) == set(full) == set(RIG.tag_ids().values())
    for tag_id, corners in full.items():
        np.testing.assert_allclose(in_regions[tag_id], corners, atol=REGION_CORNER_TOL_PX)
    # the pose solve uses the full intrinsics: the same shoe poses
    obs_full, obs_regions = foot_poses(scenes[scene][0], RIG), foot_poses(regions, RIG)
    for side in ("left", "right"):
        dp, da = _pose_error(obs_full.feet_world[side], obs_regions.feet_world[side])
        assert dp < 1e-5 and da < 1e-3, (side, dp, da)


@pytest.mark.parametrize("scene", ["front/lifted", "sim/sim_flat"])
def test_tags_in_regions_are_found_whatever_the_margin(scenes, scene):
    """Tight or wide, a crop holding the tag and its quiet zone finds it.

    Guards the crops' edge padding: without it OpenCV drops a tag whose
    crop edge runs about half a marker side from it.
    """
    ids = [mount.id for mount, _ in _rig_tags(scenes[scene][2])]
    for margin in range(12, 100, 4):
        for tag_id, region in zip(ids, _regions_around_tags(scenes[scene], margin), strict=True):
            assert tag_id in detect_tags_in_regions([region]), (tag_id, margin)


def test_tags_in_regions_overlapping_cut_or_badly_placed(scenes):
    scene = scenes["front/flat"]
    image = scene[0]
    full = detect_tags(image)
    world = RIG.world_tag.id
    tight = _regions_around_tags(scene, margin_px=24.0)
    # the whole frame as a region as well: each tag once, with the same corners
    both = detect_tags_in_regions([*tight, ImageRegion(x0=0, y0=0, image=image)])
    assert set(both) == set(full)
    np.testing.assert_allclose(both[world], full[world], atol=REGION_CORNER_TOL_PX)
    # a crop that cuts through a tag does not see it
    r = tight[0]
    cut = ImageRegion(x0=r.x0, y0=r.y0, image=r.image[:, : r.image.shape[1] // 2].copy())
    assert world not in detect_tags_in_regions([cut])
    assert detect_tags_in_regions([]) == {}
    with pytest.raises(TagNotSeenError, match="world"):
        foot_poses([], RIG)
    for x0, y0 in ((-1, 0), (0, 2.5)):
        with pytest.raises(ValueError, match="non-negative integers"):
            detect_tags_in_regions([ImageRegion(x0=x0, y0=y0, image=r.image)])  # type: ignore[arg-type]


# --- shoe poses --------------------------------------------------------------------


@pytest.mark.parametrize("scene", list(SCENES))
def test_foot_poses_recover_shoes_within_1mm_half_degree(scenes, scene):
    image, T_world_cam, truth = scenes[scene]
    obs = foot_poses(image, RIG)
    assert obs.tags_detected == (0, 1, 2)
    np.testing.assert_allclose(obs.T_cam_world, invert(T_world_cam), atol=1e-3)
    for side in ("left", "right"):
        dp, da = _pose_error(truth[side], obs.feet_world[side])
        assert dp < POSITION_TOL_M, f"{side}: {dp * 1e3:.2f} mm"
        assert da < ANGLE_TOL_DEG, f"{side}: {da:.2f} deg"
    assert max(obs.reprojection_px.values()) < 0.2


@pytest.mark.parametrize("scene", ["front/lifted", "sim/sim_flat", "sim/sim_lifted"])
def test_foot_poses_survive_degraded_images(scene):
    """Out-of-focus (1.2 px blur), noisy (4 grey levels) frames still meet the tolerance."""
    image, _, truth = _scene(scene, seed=7, **DEGRADED_IMAGING)
    obs = foot_poses(image, RIG)
    for side in ("left", "right"):
        dp, da = _pose_error(truth[side], obs.feet_world[side])
        assert dp < POSITION_TOL_M and da < ANGLE_TOL_DEG, (side, dp, da)


def test_foot_poses_with_the_shipped_rig_file():
    rig = default_rig()
    eye, target, feet_name = SCENES["sim/sim_lifted"]
    feet = FEET[feet_name]
    image = render_rig(rig, feet, look_at(eye, target), **IMAGING)
    obs = foot_poses(image, rig)
    for side in ("left", "right"):
        dp, da = _pose_error(feet[side], obs.feet_world[side])
        assert dp < POSITION_TOL_M and da < ANGLE_TOL_DEG


def test_foot_poses_use_the_tag_mounts():
    """A world tag mounted off the world origin still yields world-frame shoe poses."""
    M = pose_matrix(np.array([-0.05, 0.02, 0.0]), np.radians([0.0, 0.0, 20.0]))
    rig = RIG.model_copy(
        update={
            "world_tag": RIG.world_tag.model_copy(
                update={"position_m": (-0.05, 0.02, 0.0), "rpy_rad": (0.0, 0.0, np.radians(20))}
            )
        }
    )
    eye, target, _ = SCENES["front/lifted"]
    T_world_cam = look_at(eye, target)
    feet = FEET["lifted"]
    image = render_rig(rig, feet, T_world_cam, T_world_worldtag=M, **IMAGING)
    obs = foot_poses(image, rig)
    for side in ("left", "right"):
        dp, da = _pose_error(feet[side], obs.feet_world[side])
        assert dp < POSITION_TOL_M and da < ANGLE_TOL_DEG


@pytest.mark.parametrize("missing", ["world", "left", "right"])
def test_missing_tag_raises_naming_it(missing):
    eye, target, _ = SCENES["front/flat"]
    image = render_rig(RIG, FEET["flat"], look_at(eye, target), omit=(missing,))
    with pytest.raises(TagNotSeenError) as info:
        foot_poses(image, RIG)
    err = info.value
    assert isinstance(err, SensingError)
    assert err.tag == missing and err.tag_id == RIG.tag_ids()[missing]
    assert set(err.detected) == set(RIG.tag_ids().values()) - {err.tag_id}
    assert missing in str(err) and "detected ids" in str(err)


# --- frames (Eqs. 3-6) ----------------------------------------------------------------


def test_euler_zyx_round_trips():
    rng = np.random.default_rng(1)
    for _ in range(200):
        rpy = rng.uniform([-np.pi, -np.pi / 2 + 1e-3, -np.pi], [np.pi, np.pi / 2 - 1e-3, np.pi])
        R = matrix_from_euler_zyx(*rpy)
        np.testing.assert_allclose(euler_zyx_from_matrix(R), rpy, atol=1e-9)
        T = pose_matrix(rng.normal(size=3), rpy)
        np.testing.assert_allclose(pose_vector(T), np.concatenate([T[:3, 3], rpy]), atol=1e-9)
        np.testing.assert_allclose(invert(T) @ T, np.eye(4), atol=1e-12)


def test_floating_base_removes_roll_and_pitch_keeps_yaw_and_origin():
    T = pose_matrix(np.array([0.2, -0.05, 0.01]), np.array([0.1, -0.2, 0.7]))
    B = floating_base(T)
    np.testing.assert_allclose(B[:3, 3], T[:3, 3])
    np.testing.assert_allclose(B[:3, :3], rot_z(0.7), atol=1e-12)
    np.testing.assert_allclose(pose_vector(B)[3:], [0.0, 0.0, 0.7], atol=1e-12)
    np.testing.assert_allclose(B[2, :3], [0.0, 0.0, 1.0], atol=1e-12)  # z stays vertical
    with pytest.raises(ValueError, match="4x4"):
        floating_base(np.eye(3))


def test_pose_in_base_hand_example():
    # base at (1, 2, 0) yawed 90 deg: world +x is base -y, world +y is base +x
    base = pose_matrix(np.array([1.0, 2.0, 0.0]), np.array([0.0, 0.0, np.pi / 2]))
    shoe = pose_matrix(np.array([1.1, 2.3, 0.04]), np.array([0.05, 0.0, np.pi / 2 + 0.1]))
    np.testing.assert_allclose(
        pose_in_base(base, shoe), [0.3, -0.1, 0.04, 0.05, 0.0, 0.1], atol=1e-12
    )
    # the support foot itself, tilted: only its roll and pitch remain in its own base
    support = pose_matrix(np.array([0.2, 0.0, 0.0]), np.array([0.03, -0.02, 0.4]))
    p = pose_in_base(floating_base(support), support)
    np.testing.assert_allclose(p, [0.0, 0.0, 0.0, 0.03, -0.02, 0.0], atol=1e-12)
