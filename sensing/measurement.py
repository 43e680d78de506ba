"""What one measurement of the robot contains, in the frames the cost uses.

A :class:`Measurement` is produced by :func:`proprio.sensing.pipeline.measure` from
raw driver data (load-cell voltages, one camera frame) and the rig layout.
Behaviours put it on the blackboard; the cost function reads it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from proprio.contracts import Side
from proprio.errors import UserError

__all__ = ["Measurement", "SensingError", "TagNotSeenError", "UndefinedCopError"]


class SensingError(UserError, RuntimeError):
    """Sensors gave data from which the requested quantity cannot be computed."""


class TagNotSeenError(SensingError):
    """An AprilTag needed for a pose was not detected; ``tag`` names it."""

    def __init__(self, tag: str, tag_id: int, detected: tuple[int, ...]):
        self.tag, self.tag_id, self.detected = tag, tag_id, detected
        super().__init__(
            f"{tag} tag (id {tag_id}) not seen by the camera; detected ids: {list(detected)}"
        )


class UndefinedCopError(SensingError):
    """The CoP is undefined: the shoes carry (almost) no load."""


@dataclass(frozen=True)
class Measurement:
    """One measurement.  Positions in metres, angles in radians.

    - ``forces_n``: (8,) calibrated cell forces, rig cell order.
    - ``grf_n``: total vertical ground-reaction force; ``grf_side_n`` per shoe.
    - ``feet_world``: side -> 4x4 shoe pose in the world-tag frame.
    - ``base_side``: the support foot whose yaw-only frame is the floating base.
    - ``feet_base``: side -> [x, y, z, alpha, beta, gamma] in the floating base.
    - ``cop_base``: [x, y] CoP in the floating base over both shoes, or None
      when undefined (``cop_undefined_reason`` then says why).  Never NaN.
    - ``cop_world``: same CoP in the world-tag frame, or None.
    - ``cells_base``: (8, 2) cell positions in the floating base (used by the CoP).
    - ``torso_tilt_rad``: (roll, pitch) of the torso from the robot's inertial
      unit, or None when the measurement was taken without it.
    - ``joints_rad``: the measured joint angles at the measurement, or None
      when taken without them (the cost's posture term reads them).
    - ``shoe_gap_m``: the gap between the two shoe plates on the floor
      (:mod:`proprio.sensing.clearance`, from the shoe poses vision
      measured), 0 when they touch, or None when not measured (the cost's
      clearance term reads it).
    - ``extra``: diagnostics by name (reading counts, noise, reprojection errors).
    """

    t: float
    raw_v: np.ndarray
    forces_n: np.ndarray
    grf_n: float
    grf_side_n: dict[Side, float]
    feet_world: dict[Side, np.ndarray]
    base_side: Side
    feet_base: dict[Side, np.ndarray]
    cop_base: np.ndarray | None
    cop_world: np.ndarray | None
    cells_base: np.ndarray
    tags_detected: tuple[int, ...]
    cop_undefined_reason: str | None = None
    torso_tilt_rad: tuple[float, float] | None = None
    extra: dict[str, float] = field(default_factory=dict)
    joints_rad: dict[str, float] | None = None
    shoe_gap_m: float | None = None
