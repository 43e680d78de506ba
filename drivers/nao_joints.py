"""NAO V6 joint names and limits, as NAOqi's ``ALMotion.getLimits`` reports them.

This is what any NAO tells a client, so it is allowed on the controller's
side of the model-free boundary (no lengths, no masses); so are its named
postures (ALRobotPosture's: joint angles only).  ``proprio validate``
uses it to check task files offline; drivers report the robot's own values.
Velocities are NAOqi's maximum joint speeds (rad/s).
"""

from __future__ import annotations

__all__ = [
    "LEG_JOINTS",
    "NAO_JOINT_LIMITS",
    "NAO_JOINT_NAMES",
    "NAO_MAX_VELOCITY_RAD_S",
    "NAO_POSTURES",
]

#: (lower, upper) in rad.
NAO_JOINT_LIMITS: dict[str, tuple[float, float]] = {
    "HeadYaw": (-2.0857, 2.0857),
    "HeadPitch": (-0.6720, 0.5149),
    "LShoulderPitch": (-2.0857, 2.0857),
    "LShoulderRoll": (-0.3142, 1.3265),
    "LElbowYaw": (-2.0857, 2.0857),
    "LElbowRoll": (-1.5446, -0.0349),
    "LWristYaw": (-1.8238, 1.8238),
    "LHipYawPitch": (-1.145303, 0.740810),
    "LHipRoll": (-0.379472, 0.790477),
    "LHipPitch": (-1.535889, 0.484090),
    "LKneePitch": (-0.092346, 2.112528),
    "LAnklePitch": (-1.189516, 0.922747),
    "LAnkleRoll": (-0.397880, 0.769001),
    "RHipYawPitch": (-1.145303, 0.740810),
    "RHipRoll": (-0.790477, 0.379472),
    "RHipPitch": (-1.535889, 0.484090),
    "RKneePitch": (-0.103083, 2.120198),
    "RAnklePitch": (-1.186448, 0.932056),
    "RAnkleRoll": (-0.768992, 0.397935),
    "RShoulderPitch": (-2.0857, 2.0857),
    "RShoulderRoll": (-1.3265, 0.3142),
    "RElbowYaw": (-2.0857, 2.0857),
    "RElbowRoll": (0.0349, 1.5446),
    "RWristYaw": (-1.8238, 1.8238),
}
NAO_JOINT_NAMES: tuple[str, ...] = tuple(NAO_JOINT_LIMITS)

_ROLL_SPEED = 4.16
_PITCH_SPEED = 6.40
_ARM_SPEED = 8.27
#: Maximum joint speed per joint (rad/s).
NAO_MAX_VELOCITY_RAD_S: dict[str, float] = {
    name: (
        _ROLL_SPEED
        if name.endswith(("HipRoll", "AnkleRoll", "HipYawPitch"))
        else _PITCH_SPEED
        if name.endswith(("HipPitch", "KneePitch", "AnklePitch"))
        else _ARM_SPEED
    )
    for name in NAO_JOINT_NAMES
}

LEG_JOINTS: tuple[str, ...] = tuple(
    n for n in NAO_JOINT_NAMES if n[1:].startswith(("Hip", "Knee", "Ankle"))
)

#: Named postures (rad, every joint): ``stand`` is NAOqi's StandInit, what a
#: task's ``start_posture: stand`` moves a NAO to.
NAO_POSTURES: dict[str, dict[str, float]] = {
    "stand": {
        "HeadYaw": 0.0,
        "HeadPitch": 0.0,
        "LShoulderPitch": 1.4,
        "LShoulderRoll": 0.3,
        "LElbowYaw": -1.39,
        "LElbowRoll": -1.01,
        "LWristYaw": 0.0,
        "LHipYawPitch": 0.0,
        "LHipRoll": 0.0,
        "LHipPitch": -0.45,
        "LKneePitch": 0.7,
        "LAnklePitch": -0.35,
        "LAnkleRoll": 0.0,
        "RHipYawPitch": 0.0,
        "RHipRoll": 0.0,
        "RHipPitch": -0.45,
        "RKneePitch": 0.7,
        "RAnklePitch": -0.35,
        "RAnkleRoll": 0.0,
        "RShoulderPitch": 1.4,
        "RShoulderRoll": -0.3,
        "RElbowYaw": 1.39,
        "RElbowRoll": 1.01,
        "RWristYaw": 0.0,
    }
}
