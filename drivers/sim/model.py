"""MJCF builder for the simulated NAO V6 on the force-sensing-shoe rig.

Everything physical about the simulated robot lives here (and only under
``drivers/``): the kinematic tree, masses, inertias, joint limits and actuation
from ``shared/reference/nao_v6.md``, plus the rig hardware (shoes, load-cell
contact spheres, AprilTags, camera) built from the rig YAML so that the
controller's sensor layout and the simulated world agree by construction.

Design decisions, and why:

- ``<compiler angle="radian"/>``: the joint table is in radians; without it
  MJCF reads ``range`` in degrees and silently locks the knees.
- Leg servos are *stiffer* than the public model (kp 21 N·m/rad): standing must
  track within 0.01 rad while a StandInit ankle carries ~0.6 N·m, but not so
  stiff that single-joint searches in double support make the feet slip (see
  :data:`SERVO_KP_NM_PER_RAD`).  The force limit stays at NAO's ±5 N·m, so
  single support still saturates HipRoll.
- One motor for both HipYawPitch joints: only LHipYawPitch has an actuator;
  RHipYawPitch follows through a stiff joint equality.
- Only the 8 load-cell spheres touch the floor (contype 0 / conaffinity 1
  against a floor of contype 1), so every floor contact is a load-cell reading.
  Feet, shoe plates and tag brackets collide with each other (bit 2) so the
  feet cannot pass through one another; nothing else collides.
- Tags are thin slab meshes with explicit texture coordinates, so the marker
  image orientation on the plane is defined here, not by MuJoCo's box-face
  texture mapping (a classic source of flipped tags).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from proprio.contracts import CameraIntrinsics, RigLayout, TagMount
from proprio.sensing.transforms import invert, pose_matrix

__all__ = [
    "ARM_JOINTS",
    "BODY_NAMES",
    "CELL_SPHERE_RADIUS_M",
    "CONTROL_PERIOD_S",
    "DEFAULT_TIMESTEP_S",
    "FOOT_SOLE_Z_M",
    "HEAD_JOINTS",
    "JOINTS",
    "JointSpec",
    "LEG_JOINTS",
    "RIG_CAMERA_NAME",
    "SERVO_FORCE_LIMIT_NM",
    "SERVO_KP_NM_PER_RAD",
    "ROLL_SERVO_KP_NM_PER_RAD",
    "ROLL_SERVO_KV_NM_S_PER_RAD",
    "SERVO_KV_NM_S_PER_RAD",
    "SHOE_PLATE_MASS_KG",
    "SOLE_CENTRE_LEFT_M",
    "STAND_INIT",
    "SimModelSpec",
    "WorldLayout",
    "build_mjcf",
    "default_world_layout",
    "look_at_camera",
    "tag_texture",
    "world_tag_pose_mj",
]

# --------------------------------------------------------------------------
# Numerical and actuation constants
# --------------------------------------------------------------------------

#: Physics time step (s).  2 ms keeps the stiff servos and 4 mm contact spheres
#: stable with the implicit-fast integrator and costs ~25 µs per step.
DEFAULT_TIMESTEP_S = 0.002
#: NAOqi's motion cycle (s): joint commands change at 50 Hz.
CONTROL_PERIOD_S = 0.02

#: Position-servo stiffness (N·m/rad).  Why 100 and not the public model's 21:
#: in StandInit the most loaded leg joint (AnklePitch) carries ~0.6 N·m of
#: gravity torque, so kp 21 would sag ~0.03 rad and miss the 0.01 rad tracking
#: goal; kp 100 sags 0.006 rad.  Why not stiffer: in double support the legs
#: form a closed chain, and perturbing one joint (a finite-difference search)
#: makes the servos fight through the feet; at kp 200 that internal force
#: made the shoes slip ~10 mm over 40 searches of 0.02 rad, at kp 100 < 1 mm
#: (real NAO joints are compliant too: backlash and soft servos).  The
#: ±5 N·m force limit is NAO's, so single support still saturates HipRoll.
SERVO_KP_NM_PER_RAD = 100.0
#: Roll-servo stiffness (N·m/rad) of HipRoll and AnkleRoll.  In a symmetric
#: stance these joints carry almost no load, so they track within 0.01 rad at
#: any kp; what their stiffness sets is how hard a single-joint roll probe in
#: double support (a closed chain) pushes the feet apart.  At kp 100 an
#: asymmetric 0.065 rad step saturates 5 N·m and slides a loaded shoe ~27 mm
#: sideways; at 40 it stays within friction.  Soft roll joints also make
#: HipRoll sag under a single-leg load, as on the real NAO (the seed paper's
#: first hardware problem).
ROLL_SERVO_KP_NM_PER_RAD = 40.0
#: Servo derivative gain (N·m·s/rad): with the joint damping this makes a leg
#: joint about critically damped for its ~0.05 kg·m² effective inertia
#: (armature plus link): 2·sqrt(100·0.05) ≈ 4.5 = 3.4 + 1.08.
SERVO_KV_NM_S_PER_RAD = 3.4
#: Roll-servo derivative gain: critically damped as above, 2·sqrt(40·0.05) - 1.08.
ROLL_SERVO_KV_NM_S_PER_RAD = 1.7
#: NAO's joint torque limit used by the public model (N·m).
SERVO_FORCE_LIMIT_NM = 5.0
#: Joint damping (N·m·s/rad), armature (kg·m²), friction loss (N·m): nao_v6.md.
JOINT_DAMPING_NM_S_PER_RAD = 1.08
JOINT_ARMATURE_KG_M2 = 0.045
JOINT_FRICTIONLOSS_NM = 0.03

# --------------------------------------------------------------------------
# Robot facts (nao_v6.md).  Left side given; the right side mirrors y.
# --------------------------------------------------------------------------

#: Sole plane below the ankle joints (m): FootHeight 45.19 mm.
FOOT_SOLE_Z_M = -0.04519
#: Sole outline of the left foot in the ankle frame (m): x range, y range.
SOLE_X_RANGE_M = (-0.0546, 0.1001)
SOLE_Y_RANGE_LEFT_M = (-0.0388, 0.0517)
#: Centre of the left sole outline in the ankle frame (m).
SOLE_CENTRE_LEFT_M = (
    0.5 * (SOLE_X_RANGE_M[0] + SOLE_X_RANGE_M[1]),
    0.5 * (SOLE_Y_RANGE_LEFT_M[0] + SOLE_Y_RANGE_LEFT_M[1]),
)


@dataclass(frozen=True)
class _Inertial:
    mass: float
    com: tuple[float, float, float]
    diag: tuple[float, float, float]


#: Left-side (and central) link inertials: mass (kg), CoM (m), principal inertia (kg·m²).
_INERTIALS: dict[str, _Inertial] = {
    "Torso": _Inertial(1.04956, (-0.00413, 0.0, 0.04342), (5.06e-3, 4.88e-3, 1.61e-3)),
    "Neck": _Inertial(0.07842, (-0.00001, 0.0, -0.02742), (7.50e-5, 7.60e-5, 5.5e-6)),
    "Head": _Inertial(0.65973, (0.00109, 0.00146, 0.05719), (2.93e-3, 2.84e-3, 7.17e-4)),
    "Pelvis": _Inertial(0.06981, (-0.00781, -0.01114, 0.02661), (8.15e-5, 1.01e-4, 6.26e-5)),
    "Hip": _Inertial(0.14053, (-0.01549, 0.00029, -0.00515), (2.76e-5, 9.83e-5, 8.81e-5)),
    "Thigh": _Inertial(0.38968, (0.00138, 0.00221, -0.05373), (1.64e-3, 1.59e-3, 3.04e-4)),
    "Tibia": _Inertial(0.30142, (0.00453, 0.00225, -0.04936), (1.18e-3, 1.13e-3, 1.93e-4)),
    "AnklePitch": _Inertial(0.13416, (0.00045, 0.00029, 0.00685), (3.85e-5, 7.43e-5, 5.49e-5)),
    "Foot": _Inertial(0.17184, (0.02542, 0.00330, -0.03239), (2.69e-4, 6.44e-4, 5.26e-4)),
    "Shoulder": _Inertial(0.09304, (-0.00165, -0.02663, 0.00014), (8.43e-5, 1.42e-5, 8.64e-5)),
    "Biceps": _Inertial(0.15777, (0.02455, 0.00563, 0.00330), (9.39e-5, 3.72e-4, 3.42e-4)),
    "Elbow": _Inertial(0.06483, (-0.02744, 0.0, -0.00014), (5.6e-6, 7.54e-5, 7.64e-5)),
    "ForeArm": _Inertial(0.07761, (0.02556, 0.00281, 0.00076), (2.53e-5, 8.91e-5, 8.73e-5)),
    "Hand": _Inertial(0.18533, (0.03434, -0.00088, 0.00308), (7.05e-5, 3.56e-4, 3.52e-4)),
}


@dataclass(frozen=True)
class JointSpec:
    """One NAO joint: limits (rad), NAOqi max velocity (rad/s), StandInit angle (rad)."""

    name: str
    lower: float
    upper: float
    max_velocity: float
    stand_init: float


#: NAOqi getLimits() maximum velocities (rad/s) by motor type.
_VEL_HEAD_YAW = 8.26797
_VEL_HEAD_PITCH = 7.19407
_VEL_LEG_ROLL = 4.16174  # HipYawPitch, HipRoll, AnkleRoll
_VEL_LEG_PITCH = 6.40239  # HipPitch, KneePitch, AnklePitch
_VEL_ARM_A = 8.26797  # ShoulderPitch, ElbowYaw
_VEL_ARM_B = 7.19407  # ShoulderRoll, ElbowRoll
_VEL_WRIST = 24.6229

#: All joints in NAOqi's "Body" order (without the hands' open/close joints).
JOINTS: tuple[JointSpec, ...] = (
    JointSpec("HeadYaw", -2.0857, 2.0857, _VEL_HEAD_YAW, 0.0),
    JointSpec("HeadPitch", -0.6720, 0.5149, _VEL_HEAD_PITCH, 0.0),
    JointSpec("LShoulderPitch", -2.0857, 2.0857, _VEL_ARM_A, 1.40),
    JointSpec("LShoulderRoll", -0.3142, 1.3265, _VEL_ARM_B, 0.30),
    JointSpec("LElbowYaw", -2.0857, 2.0857, _VEL_ARM_A, -1.39),
    JointSpec("LElbowRoll", -1.5446, -0.0349, _VEL_ARM_B, -1.01),
    JointSpec("LWristYaw", -1.8238, 1.8238, _VEL_WRIST, 0.0),
    JointSpec("LHipYawPitch", -1.145303, 0.740810, _VEL_LEG_ROLL, 0.0),
    JointSpec("LHipRoll", -0.379472, 0.790477, _VEL_LEG_ROLL, 0.0),
    JointSpec("LHipPitch", -1.535889, 0.484090, _VEL_LEG_PITCH, -0.45),
    JointSpec("LKneePitch", -0.092346, 2.112528, _VEL_LEG_PITCH, 0.70),
    JointSpec("LAnklePitch", -1.189516, 0.922747, _VEL_LEG_PITCH, -0.35),
    JointSpec("LAnkleRoll", -0.397880, 0.769001, _VEL_LEG_ROLL, 0.0),
    JointSpec("RHipYawPitch", -1.145303, 0.740810, _VEL_LEG_ROLL, 0.0),
    JointSpec("RHipRoll", -0.790477, 0.379472, _VEL_LEG_ROLL, 0.0),
    JointSpec("RHipPitch", -1.535889, 0.484090, _VEL_LEG_PITCH, -0.45),
    JointSpec("RKneePitch", -0.103083, 2.120198, _VEL_LEG_PITCH, 0.70),
    JointSpec("RAnklePitch", -1.186448, 0.932056, _VEL_LEG_PITCH, -0.35),
    JointSpec("RAnkleRoll", -0.768992, 0.397935, _VEL_LEG_ROLL, 0.0),
    JointSpec("RShoulderPitch", -2.0857, 2.0857, _VEL_ARM_A, 1.40),
    JointSpec("RShoulderRoll", -1.3265, 0.3142, _VEL_ARM_B, -0.30),
    JointSpec("RElbowYaw", -2.0857, 2.0857, _VEL_ARM_A, 1.39),
    JointSpec("RElbowRoll", 0.0349, 1.5446, _VEL_ARM_B, 1.01),
    JointSpec("RWristYaw", -1.8238, 1.8238, _VEL_WRIST, 0.0),
)
_JOINT_BY_NAME = {j.name: j for j in JOINTS}

HEAD_JOINTS: tuple[str, ...] = ("HeadYaw", "HeadPitch")
LEG_JOINTS: tuple[str, ...] = tuple(
    f"{s}{n}"
    for s in "LR"
    for n in ("HipYawPitch", "HipRoll", "HipPitch", "KneePitch", "AnklePitch", "AnkleRoll")
)
ARM_JOINTS: tuple[str, ...] = tuple(
    f"{s}{n}"
    for s in "LR"
    for n in ("ShoulderPitch", "ShoulderRoll", "ElbowYaw", "ElbowRoll", "WristYaw")
)
#: StandInit posture (rad), every joint.
STAND_INIT: dict[str, float] = {j.name: j.stand_init for j in JOINTS}

#: Robot body names (MJCF), the choices for ``payload_body``.
BODY_NAMES: tuple[str, ...] = (
    "Torso",
    "Neck",
    "Head",
    *(f"{s}{n}" for s in "LR" for n in ("Pelvis", "Hip", "Thigh", "Tibia", "AnklePitch", "Foot")),
    *(f"{s}{n}" for s in "LR" for n in ("Shoulder", "Biceps", "Elbow", "ForeArm", "Hand")),
)

# --------------------------------------------------------------------------
# Rig hardware constants
# --------------------------------------------------------------------------

#: Radius of each load-cell contact sphere (m).  Small, so the contact point
#: stays within ~r·tilt of the cell's nominal position when the shoe tilts.
CELL_SPHERE_RADIUS_M = 0.004
#: Shoe plate thickness (m); its underside rests on the cell spheres.
SHOE_PLATE_THICKNESS_M = 0.006
#: Shoe plate (plus cells and tag bracket) mass (kg), a light printed plate.
SHOE_PLATE_MASS_KG = 0.08
#: Thickness of a tag bracket under its tag (m).
TAG_BRACKET_THICKNESS_M = 0.003
#: Thickness of a printed tag slab (m); its top face is the tag plane.
TAG_SLAB_THICKNESS_M = 0.0002
#: White quiet zone around each marker, in marker cells (one cell = size/8).
TAG_QUIET_ZONE_CELLS = 1
#: Cells across a 36h11 marker including its black border.
TAG_MARKER_CELLS = 8
#: Texture resolution per marker cell (px); mipmapping does the minification.
TAG_TEXTURE_CELL_PX = 32
#: Floor contact: solref time constant (s) and damping ratio for the cell spheres.
CELL_SOLREF = (0.008, 1.0)
#: Contact impedance of the cell spheres (dmin, dmax, width): nearly rigid.
CELL_SOLIMP = (0.95, 0.99, 0.001)
#: Sliding friction of the cell pads on the bench.
CELL_FRICTION = 1.0
#: Name of the measuring camera in the MJCF.
RIG_CAMERA_NAME = "rig_camera"


@dataclass(frozen=True)
class WorldLayout:
    """Where the rig hardware sits in the MuJoCo world (m).

    The robot starts with the midpoint of its two shoe frames at the MuJoCo
    origin, walking +x.  The world tag and the camera are placed relative to
    that; the controller's world frame is the world tag's frame, so the
    driver converts everything through ``T_mj_worldtag``.
    """

    world_tag_position: tuple[float, float, float]
    world_tag_yaw: float
    camera_eye: tuple[float, float, float]
    camera_target: tuple[float, float, float]


def default_world_layout() -> WorldLayout:
    """The shipped layout: world tag beside the walk path, camera ahead looking back/down.

    The world tag lies left of the walk path, level with its middle, so the
    feet never cover it; the camera stands ahead of the robot, above the
    path, so that nothing of the robot lies between it and the toe tags
    (everything the robot has is behind its toe brackets).  The tag sits
    far enough out (0.22 m) that a left foot that has walked 0.14 m and
    drifted 20 mm outwards still leaves it a white margin in the image: at
    0.18 m that toe bracket touched the tag in the image and the detector
    lost it (a walk stopped there on "world tag not seen").
    """
    return WorldLayout(
        world_tag_position=(0.24, 0.22, 0.0),
        world_tag_yaw=0.0,
        camera_eye=(0.74, 0.06, 0.52),
        camera_target=(0.26, 0.07, 0.0),
    )


def look_at_camera(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """3x3 rotation of a MuJoCo camera (looks along -z, y up) at ``eye`` towards ``target``."""
    eye = np.asarray(eye, float)
    fwd = np.asarray(target, float) - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, np.array([0.0, 0.0, 1.0]))
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    return np.column_stack([right, up, -fwd])


@dataclass(frozen=True)
class SimModelSpec:
    """Everything that decides the compiled model (besides the rig YAML)."""

    mass_scale: float = 1.0
    timestep_s: float = DEFAULT_TIMESTEP_S
    payload_body: str = "Head"
    shoe_friction: float = CELL_FRICTION
    layout: WorldLayout = field(default_factory=default_world_layout)


# --------------------------------------------------------------------------
# Tags
# --------------------------------------------------------------------------


def tag_texture(tag_id: int) -> np.ndarray:
    """RGB texture of a 36h11 marker with its white quiet zone (H x W x 3, uint8).

    The black square is exactly ``TAG_MARKER_CELLS`` cells; the quiet zone adds
    ``TAG_QUIET_ZONE_CELLS`` white cells each side.  Image row 0 is the top of
    the marker as OpenCV defines it.
    """
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    side = TAG_MARKER_CELLS * TAG_TEXTURE_CELL_PX
    marker = cv2.aruco.generateImageMarker(dictionary, tag_id, side, borderBits=1)
    pad = TAG_QUIET_ZONE_CELLS * TAG_TEXTURE_CELL_PX
    marker = cv2.copyMakeBorder(marker, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    return np.repeat(marker[:, :, None], 3, axis=2)


def _tag_full_size(size_m: float) -> float:
    """Edge of the printed square including the quiet zone (m)."""
    return size_m * (TAG_MARKER_CELLS + 2 * TAG_QUIET_ZONE_CELLS) / TAG_MARKER_CELLS


def _tag_mesh_xml(name: str, size_m: float) -> str:
    """A thin slab whose top face (z = 0) carries the marker, in the tag's OpenCV frame.

    Texture coordinates: u runs with +x (image right), v with -y (image rows
    go down), matching how MuJoCo uploads image rows.  The detection check in
    the tests guards this mapping.
    """
    h = 0.5 * _tag_full_size(size_m)
    t = TAG_SLAB_THICKNESS_M
    # top face (4 verts, textured) + bottom face (4 verts, same uv; never seen)
    xy = [(-h, h), (h, h), (h, -h), (-h, -h)]
    uv = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    verts = [(x, y, 0.0) for x, y in xy] + [(x, y, -t) for x, y in xy]
    tex = uv + uv
    faces = [
        (0, 3, 2), (0, 2, 1),  # top, normal +z
        (4, 5, 6), (4, 6, 7),  # bottom
        (0, 1, 5), (0, 5, 4), (1, 2, 6), (1, 6, 5),
        (2, 3, 7), (2, 7, 6), (3, 0, 4), (3, 4, 7),
    ]  # fmt: skip
    v = " ".join(f"{c:.6f}" for p in verts for c in p)
    tc = " ".join(f"{c:.6f}" for p in tex for c in p)
    f = " ".join(str(i) for tri in faces for i in tri)
    return f'<mesh name="{name}" vertex="{v}" texcoord="{tc}" face="{f}"/>'


# --------------------------------------------------------------------------
# MJCF assembly helpers
# --------------------------------------------------------------------------


def _fmt(v: tuple[float, ...] | np.ndarray) -> str:
    return " ".join(f"{float(x):.9g}" for x in v)


def _mirror(v: tuple[float, float, float], side: str) -> tuple[float, float, float]:
    return (v[0], -v[1], v[2]) if side == "R" else v


def _inertial_xml(key: str, side: str, scale: float) -> str:
    i = _INERTIALS[key]
    return (
        f'<inertial pos="{_fmt(_mirror(i.com, side))}" mass="{i.mass * scale:.9g}" '
        f'diaginertia="{_fmt(tuple(d * scale for d in i.diag))}"/>'
    )


def _joint_xml(name: str, axis: tuple[float, float, float]) -> str:
    j = _JOINT_BY_NAME[name]
    return f'<joint name="{name}" axis="{_fmt(axis)}" range="{j.lower:.9g} {j.upper:.9g}"/>'


_VIS = 'contype="0" conaffinity="0" group="1"'
#: Robot links touch only the floor, and only once fallen (bit 4: floor's
#: conaffinity), so a fallen robot lies on the bench instead of sinking.
_BODY = 'contype="4" conaffinity="0" group="1"'
#: The camera's own housing and tripod: group 3, hidden from the rig camera.
_HW = 'contype="0" conaffinity="0" group="3"'
#: Collision bits of feet / shoe plates / brackets: they hit each other only.
_FEET = 'contype="2" conaffinity="2" group="1"'


def _leg_xml(side: str, scale: float, rig: RigLayout, spec: SimModelSpec) -> str:
    s = 1.0 if side == "L" else -1.0
    axis_hyp = (0.0, 0.7071067811865476, -0.7071067811865476 * s)
    foot_y0, foot_y1 = SOLE_Y_RANGE_LEFT_M
    if side == "R":
        foot_y0, foot_y1 = -foot_y1, -foot_y0
    fx0, fx1 = SOLE_X_RANGE_M
    foot_half = (0.5 * (fx1 - fx0), 0.5 * (foot_y1 - foot_y0), 0.012)
    foot_centre = (0.5 * (fx0 + fx1), 0.5 * (foot_y0 + foot_y1), FOOT_SOLE_Z_M + foot_half[2])
    shoe = _shoe_xml(side, rig, spec.shoe_friction)
    return f"""
    <body name="{side}Pelvis" pos="0 {0.050 * s:.9g} -0.085">
      {_inertial_xml("Pelvis", side, scale)}
      {_joint_xml(side + "HipYawPitch", axis_hyp)}
      <geom type="sphere" size="0.022" material="robot_grey" {_VIS}/>
      <body name="{side}Hip">
        {_inertial_xml("Hip", side, scale)}
        {_joint_xml(side + "HipRoll", (1, 0, 0))}
        <body name="{side}Thigh">
          {_inertial_xml("Thigh", side, scale)}
          {_joint_xml(side + "HipPitch", (0, 1, 0))}
          <geom type="capsule" fromto="0 0 -0.01 0 0 -0.09" size="0.03"
                material="robot_white" {_BODY}/>
          <body name="{side}Tibia" pos="0 0 -0.100">
            {_inertial_xml("Tibia", side, scale)}
            {_joint_xml(side + "KneePitch", (0, 1, 0))}
            <geom type="capsule" fromto="0.005 0 -0.005 0.005 0 -0.095" size="0.027"
                  material="robot_white" {_BODY}/>
            <body name="{side}AnklePitch" pos="0 0 -0.1029">
              {_inertial_xml("AnklePitch", side, scale)}
              {_joint_xml(side + "AnklePitch", (0, 1, 0))}
              <geom type="cylinder" fromto="0 -0.02 0 0 0.02 0" size="0.018"
                    material="robot_grey" {_BODY}/>
              <body name="{side}Foot">
                {_inertial_xml("Foot", side, scale)}
                {_joint_xml(side + "AnkleRoll", (1, 0, 0))}
                <geom type="box" pos="{_fmt(foot_centre)}" size="{_fmt(foot_half)}"
                      material="robot_white" {_FEET}/>
                {shoe}
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>"""


def _shoe_origin_in_foot(side: str) -> tuple[float, float, float]:
    """Shoe frame origin in the foot (ankle) frame: under the sole centre, on the floor."""
    cx, cy = SOLE_CENTRE_LEFT_M
    if side == "R":
        cy = -cy
    z = FOOT_SOLE_Z_M - SHOE_PLATE_THICKNESS_M - 2.0 * CELL_SPHERE_RADIUS_M
    return (cx, cy, z)


def _tag_geom_xml(name: str, mesh: str, material: str, T: np.ndarray, extra: str) -> str:
    quat = _quat_from_matrix(T[:3, :3])
    # The site marks the tag frame exactly (a mesh geom's own frame is moved to
    # the mesh centroid and principal axes by the compiler, so it is not).
    return (
        f'<geom name="{name}" type="mesh" mesh="{mesh}" material="{material}" '
        f'pos="{_fmt(T[:3, 3])}" quat="{_fmt(quat)}" {extra}/>'
        f'<site name="{name}_frame" pos="{_fmt(T[:3, 3])}" quat="{_fmt(quat)}" size="0.002" '
        f'rgba="0 1 0 0" group="4"/>'
    )


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, float)
    tr = np.trace(R)
    if tr > 0:
        w = np.sqrt(1.0 + tr) * 2
        q = [0.25 * w, (R[2, 1] - R[1, 2]) / w, (R[0, 2] - R[2, 0]) / w, (R[1, 0] - R[0, 1]) / w]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        x = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = [(R[2, 1] - R[1, 2]) / x, 0.25 * x, (R[0, 1] + R[1, 0]) / x, (R[0, 2] + R[2, 0]) / x]
    elif R[1, 1] > R[2, 2]:
        y = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = [(R[0, 2] - R[2, 0]) / y, (R[0, 1] + R[1, 0]) / y, 0.25 * y, (R[1, 2] + R[2, 1]) / y]
    else:
        z = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = [(R[1, 0] - R[0, 1]) / z, (R[0, 2] + R[2, 0]) / z, (R[1, 2] + R[2, 1]) / z, 0.25 * z]
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def _shoe_xml(side: str, rig: RigLayout, friction: float = CELL_FRICTION) -> str:
    """The force-sensing shoe: plate, 4 cell spheres, tag bracket and tag, rigid to the foot."""
    layout = rig.left if side == "L" else rig.right
    lname = "left" if side == "L" else "right"
    r = CELL_SPHERE_RADIUS_M
    plate_z0 = 2.0 * r
    plate_z1 = plate_z0 + SHOE_PLATE_THICKNESS_M
    outline = np.asarray(layout.outline_m, float)
    x0, y0 = outline.min(axis=0)
    x1, y1 = outline.max(axis=0)
    plate = (
        f'<geom name="{lname}_plate" type="box" '
        f'pos="{_fmt((0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (plate_z0 + plate_z1)))}" '
        f'size="{_fmt((0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.5 * SHOE_PLATE_THICKNESS_M))}" '
        f'material="shoe" {_FEET}/>'
    )
    cells = []
    for k, cell in enumerate(layout.cells):
        px, py = cell.position_m
        cells.append(
            f'<geom name="{lname}_cell{k}" type="sphere" size="{r:.9g}" '
            f'pos="{_fmt((px, py, r))}" material="cell" contype="0" conaffinity="1" '
            f'condim="3" friction="{friction:.9g} 0.005 0.0001" priority="1" '
            f'solref="{_fmt(CELL_SOLREF)}" solimp="{_fmt(CELL_SOLIMP)}" group="1"/>'
        )
        # the load-cell housing between sphere and plate (visual only)
        cells.append(
            f'<geom type="cylinder" size="{1.6 * r:.9g} {0.5 * r:.9g}" '
            f'pos="{_fmt((px, py, 1.5 * r))}" material="cell_body" {_VIS}/>'
        )
    T_tag = layout.tag.matrix()
    full = _tag_full_size(layout.tag.size_m)
    # bracket: from the plate's front edge to under the tag, just below the tag plane
    tag_x, tag_y, tag_z = T_tag[:3, 3]
    bx0 = min(x1 - 0.01, tag_x - 0.5 * full)
    bx1 = tag_x + 0.5 * full + 0.002
    bz1 = tag_z - TAG_SLAB_THICKNESS_M
    bz0 = bz1 - TAG_BRACKET_THICKNESS_M
    by = 0.5 * full + 0.002
    bracket = (
        f'<geom name="{lname}_bracket" type="box" '
        f'pos="{_fmt((0.5 * (bx0 + bx1), tag_y, 0.5 * (bz0 + bz1)))}" '
        f'size="{_fmt((0.5 * (bx1 - bx0), by, 0.5 * (bz1 - bz0)))}" '
        f'material="bracket" {_FEET}/>'
    )
    tag = _tag_geom_xml(f"{lname}_tag", f"tagmesh_{lname}", f"tagmat_{lname}", T_tag, _VIS)
    return f"""
                <body name="{lname}_shoe" pos="{_fmt(_shoe_origin_in_foot(side))}">
                  <inertial pos="0 0 {0.5 * (plate_z0 + plate_z1):.9g}"
                            mass="{SHOE_PLATE_MASS_KG}"
                            diaginertia="{
        _fmt(_box_inertia(SHOE_PLATE_MASS_KG, x1 - x0, y1 - y0, SHOE_PLATE_THICKNESS_M))
    }"/>
                  <site name="{lname}_shoe_frame" size="0.002" rgba="1 0 0 0" group="4"/>
                  {plate}
                  {"".join(cells)}
                  {bracket}
                  {tag}
                </body>"""


def _box_inertia(m: float, a: float, b: float, c: float) -> tuple[float, float, float]:
    return (m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12)


def _arm_xml(side: str, scale: float) -> str:
    s = 1.0 if side == "L" else -1.0
    return f"""
    <body name="{side}Shoulder" pos="0 {0.098 * s:.9g} 0.100">
      {_inertial_xml("Shoulder", side, scale)}
      {_joint_xml(side + "ShoulderPitch", (0, 1, 0))}
      <geom type="sphere" size="0.03" material="robot_white" {_VIS}/>
      <body name="{side}Biceps">
        {_inertial_xml("Biceps", side, scale)}
        {_joint_xml(side + "ShoulderRoll", (0, 0, 1))}
        <geom type="capsule" fromto="0.01 {0.01 * s:.9g} 0 0.09 {0.012 * s:.9g} 0" size="0.024"
              material="robot_white" {_BODY}/>
        <body name="{side}Elbow" pos="0.105 {0.015 * s:.9g} 0">
          {_inertial_xml("Elbow", side, scale)}
          {_joint_xml(side + "ElbowYaw", (1, 0, 0))}
          <geom type="sphere" size="0.02" material="robot_grey" {_VIS}/>
          <body name="{side}ForeArm">
            {_inertial_xml("ForeArm", side, scale)}
            {_joint_xml(side + "ElbowRoll", (0, 0, 1))}
            <geom type="capsule" fromto="0.01 0 0 0.05 0 0" size="0.021"
                  material="robot_white" {_BODY}/>
            <body name="{side}Hand" pos="0.05595 0 0">
              {_inertial_xml("Hand", side, scale)}
              {_joint_xml(side + "WristYaw", (1, 0, 0))}
              <geom type="capsule" fromto="0.0 0 0 0.05 0 0" size="0.018"
                    material="robot_grey" {_BODY}/>
            </body>
          </body>
        </body>
      </body>
    </body>"""


def _camera_xml(cam: CameraIntrinsics, layout: WorldLayout) -> str:
    """The rig camera with the rig's intrinsics, and a visual tripod for overviews."""
    R = look_at_camera(np.asarray(layout.camera_eye), np.asarray(layout.camera_target))
    eye = np.asarray(layout.camera_eye)
    # MuJoCo's camera is a centred pinhole with square pixels: fovy fixes fy and
    # the principal point is the image centre, which in OpenCV's convention
    # (pixel centres at integers) is (W/2 - 0.5, H/2 - 0.5).  The driver checks
    # the rig intrinsics agree (see check_intrinsics_supported).
    fovy_deg = np.degrees(2.0 * np.arctan(0.5 * cam.height_px / cam.fy))
    body_q = _quat_from_matrix(R)
    top = eye + R @ np.array([0.0, 0.0, 0.04]) - np.array([0.0, 0.0, 0.02])  # under the housing
    return f"""
    <body name="camera_mount" pos="{_fmt(eye)}" quat="{_fmt(body_q)}">
      <camera name="{RIG_CAMERA_NAME}" mode="fixed" fovy="{fovy_deg:.12g}"/>
      <geom type="box" pos="0 0 0.04" size="0.03 0.022 0.025" material="camera_body" {_HW}/>
      <geom type="cylinder" pos="0 0 0.012" size="0.014 0.006" material="lens" {_HW}/>
    </body>
    <geom type="cylinder" fromto="{_fmt(top)} {top[0]:.9g} {top[1]:.9g} 0" size="0.008"
          material="camera_body" {_HW}/>"""


def build_mjcf(rig: RigLayout, spec: SimModelSpec) -> tuple[str, dict[str, bytes]]:
    """The MJCF text of the robot on the rig, and its in-memory assets (tag textures).

    The robot is posed at StandInit by the driver after compiling; the free
    joint's initial height here only needs to be roughly right.
    """
    scale = spec.mass_scale
    lay = spec.layout
    assets: dict[str, bytes] = {}
    textures = []
    mats = []
    meshes = []
    tags: dict[str, TagMount] = {
        "world": rig.world_tag,
        "left": rig.left.tag,
        "right": rig.right.tag,
    }
    for key, tag in tags.items():
        ok, png = cv2.imencode(".png", tag_texture(tag.id))
        if not ok:  # pragma: no cover - OpenCV failure
            raise RuntimeError("cannot encode tag texture")
        fname = f"tag_{key}.png"
        assets[fname] = png.tobytes()
        textures.append(f'<texture name="tagtex_{key}" type="2d" file="{fname}"/>')
        mats.append(
            f'<material name="tagmat_{key}" texture="tagtex_{key}" specular="0" '
            f'shininess="0" reflectance="0" emission="0.15"/>'
        )
        meshes.append(_tag_mesh_xml(f"tagmesh_{key}", tag.size_m))

    T_mj_wt = pose_matrix(np.asarray(lay.world_tag_position), np.array([0, 0, lay.world_tag_yaw]))
    # the world tag's plane sits a slab thickness above the floor, lying on it
    T_mj_wt[2, 3] += TAG_SLAB_THICKNESS_M
    world_tag = _tag_geom_xml("world_tag", "tagmesh_world", "tagmat_world", T_mj_wt, _VIS)

    payload = (
        f'<body name="payload" pos="{_fmt(_body_com(spec.payload_body))}">'
        f'<inertial pos="0 0 0" mass="1e-9" '
        f'diaginertia="1e-12 1e-12 1e-12"/>'
        f'<geom name="payload_geom" type="box" size="0.02 0.02 0.02" rgba="0.9 0.4 0.1 0" '
        f"{_VIS}/></body>"
    )
    legs = _leg_xml("L", scale, rig, spec) + _leg_xml("R", scale, rig, spec)
    arms = _arm_xml("L", scale) + _arm_xml("R", scale)
    body_xml = f"""
  <body name="Torso" pos="0 0 0.34">
    <freejoint name="root"/>
    {_inertial_xml("Torso", "L", scale)}
    <site name="imu" pos="-0.008 0.006 0.029" size="0.005" group="4"/>
    <geom type="box" pos="-0.01 0 0.045" size="0.045 0.065 0.06" material="robot_white" {_BODY}/>
    <geom type="box" pos="-0.005 0 -0.035" size="0.035 0.055 0.028" material="robot_grey" {_VIS}/>
    <body name="Neck" pos="0 0 0.1265">
      {_inertial_xml("Neck", "L", scale)}
      {_joint_xml("HeadYaw", (0, 0, 1))}
      <geom type="cylinder" fromto="0 0 -0.02 0 0 0.0" size="0.015" material="robot_grey" {_VIS}/>
      <body name="Head">
        {_inertial_xml("Head", "L", scale)}
        {_joint_xml("HeadPitch", (0, 1, 0))}
        <geom type="sphere" pos="0 0 0.055" size="0.065" material="robot_white" {_BODY}/>
        <geom type="box" pos="0.045 0 0.05" size="0.025 0.05 0.018" material="visor" {_VIS}/>
      </body>
    </body>
    {legs}
    {arms}
  </body>"""
    # the payload body is attached to the named body by string insertion below
    body_xml = _attach_payload(body_xml, spec.payload_body, payload)

    ctrl = []
    for j in JOINTS:
        if j.name == "RHipYawPitch":
            continue  # one motor: LHipYawPitch drives both through the equality
        roll = j.name.endswith(("HipRoll", "AnkleRoll"))
        kp = ROLL_SERVO_KP_NM_PER_RAD if roll else SERVO_KP_NM_PER_RAD
        kv = ROLL_SERVO_KV_NM_S_PER_RAD if roll else SERVO_KV_NM_S_PER_RAD
        ctrl.append(
            f'<position name="{j.name}" joint="{j.name}" kp="{kp}" '
            f'kv="{kv}" ctrlrange="{j.lower:.9g} {j.upper:.9g}" '
            f'forcerange="{-SERVO_FORCE_LIMIT_NM} {SERVO_FORCE_LIMIT_NM}"/>'
        )
    cam = _camera_xml(rig.camera, lay)
    off_w = max(rig.camera.width_px, 1280)
    off_h = max(rig.camera.height_px, 960)
    xml = f"""<mujoco model="nao_v6_rig">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <option timestep="{spec.timestep_s:.9g}" integrator="implicitfast" cone="elliptic"
          impratio="100" gravity="0 0 -9.81"/>
  <size memory="8M"/>
  <visual>
    <global offwidth="{off_w}" offheight="{off_h}" azimuth="150" elevation="-20"/>
    <quality offsamples="8" shadowsize="2048"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <map znear="0.01" zfar="20"/>
  </visual>
  <default>
    <joint damping="{JOINT_DAMPING_NM_S_PER_RAD}" armature="{JOINT_ARMATURE_KG_M2}"
           frictionloss="{JOINT_FRICTIONLOSS_NM}"/>
    <geom solref="0.005 1"/>
    <equality solref="0.004 1" solimp="0.99 0.999 0.001"/>
  </default>
  <asset>
    {"".join(textures)}
    {"".join(mats)}
    {"".join(meshes)}
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.93 0.95 0.98"
             rgb2="0.55 0.62 0.7" width="256" height="256"/>
    <texture name="floortex" type="2d" builtin="flat" rgb1="0.62 0.62 0.6" width="64" height="64"
             mark="edge" markrgb="0.57 0.57 0.55"/>
    <material name="floor" texture="floortex" texrepeat="8 8" specular="0" shininess="0"
              reflectance="0"/>
    <material name="robot_white" rgba="0.92 0.92 0.9 1" specular="0.2" shininess="0.3"/>
    <material name="robot_grey" rgba="0.35 0.36 0.4 1" specular="0.2"/>
    <material name="visor" rgba="0.1 0.12 0.15 1" specular="0.5"/>
    <material name="shoe" rgba="0.2 0.45 0.75 1" specular="0.1"/>
    <material name="bracket" rgba="0.25 0.28 0.32 1" specular="0"/>
    <material name="cell" rgba="0.8 0.6 0.1 1"/>
    <material name="cell_body" rgba="0.7 0.7 0.72 1"/>
    <material name="camera_body" rgba="0.15 0.15 0.15 1"/>
    <material name="lens" rgba="0.05 0.05 0.1 1" specular="0.8"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.5 -0.6 2.0" dir="-0.2 0.3 -1" directional="true" castshadow="false"
           diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <light name="fill" pos="-0.6 0.6 2.0" dir="0.3 -0.3 -1" directional="true" castshadow="false"
           diffuse="0.25 0.25 0.25" specular="0 0 0"/>
    <geom name="floor" type="plane" size="3 3 0.1" material="floor" contype="1" conaffinity="4"
          condim="3" group="0"/>
    {world_tag}
    {cam}
    {body_xml}
  </worldbody>
  <equality>
    <joint name="hip_yaw_pitch_coupling" joint1="RHipYawPitch" joint2="LHipYawPitch"
           polycoef="0 1 0 0 0"/>
  </equality>
  <actuator>
    {"".join(ctrl)}
  </actuator>
  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
  </sensor>
</mujoco>"""
    return xml, assets


def _body_com(body: str) -> tuple[float, float, float]:
    """Centre of mass of a robot body in its own frame (m), right side mirrored."""
    if body[0] in "LR" and body[1:] in _INERTIALS:
        return _mirror(_INERTIALS[body[1:]].com, body[0])
    return _INERTIALS[body].com


def _attach_payload(body_xml: str, body: str, payload: str) -> str:
    """Insert the payload body (a rigid child at the body's CoM) into ``body``.

    The payload starts massless and invisible; the driver gives it its mass
    when the hardware change happens, so one compiled model serves both
    ``hardware_change`` modes.
    """
    marker = f'<body name="{body}"'
    start = body_xml.find(marker)
    if start < 0:
        raise KeyError(body)
    # the inertial line of this body follows its opening tag (and joint); insert
    # right after the opening tag's '>' - MJCF allows children in any order.
    close = body_xml.find(">", start)
    return body_xml[: close + 1] + payload + body_xml[close + 1 :]


def world_tag_pose_mj(rig: RigLayout, layout: WorldLayout) -> np.ndarray:
    """4x4 pose of the world tag's frame in MuJoCo world coordinates."""
    T = pose_matrix(np.asarray(layout.world_tag_position), np.array([0, 0, layout.world_tag_yaw]))
    T[2, 3] += TAG_SLAB_THICKNESS_M
    # the rig's world tag mount is the tag in the controller's world frame
    return T @ invert(rig.world_tag.matrix())
