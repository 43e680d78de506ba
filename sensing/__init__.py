"""Sensing: raw load-cell voltages, camera images and the rig layout -> measurements.

This package never imports MuJoCo or a simulator module and never uses a
robot model; it knows a robot only through :mod:`proprio.contracts` (the
driver protocol, the samples and the rig layout).
"""

from proprio.contracts import RigLayout, Side
from proprio.sensing.loadcells import (
    MIN_LOAD_N,
    UNLOADED_FOOT_N,
    average_raw,
    cop,
    cop_both_shoes,
    cop_shoe,
    forces_from_raw,
    grf,
    grf_per_side,
    loaded_sides,
    shoe_forces,
    validate_calibration,
)
from proprio.sensing.measurement import (
    Measurement,
    SensingError,
    TagNotSeenError,
    UndefinedCopError,
)
from proprio.sensing.pipeline import cells_in_frame, measure, measurement_to_dict
from proprio.sensing.rig import RigError, default_rig, load_rig
from proprio.sensing.sensor import RigSensor
from proprio.sensing.vision import (
    CORNER_REFINEMENTS,
    DEFAULT_CORNER_REFINEMENT,
    FootObservation,
    detect_tags,
    floating_base,
    foot_poses,
    pose_in_base,
    refine_corners_edges,
    tag_pose,
)

__all__ = [
    "CORNER_REFINEMENTS",
    "DEFAULT_CORNER_REFINEMENT",
    "MIN_LOAD_N",
    "UNLOADED_FOOT_N",
    "FootObservation",
    "Measurement",
    "RigError",
    "RigLayout",
    "RigSensor",
    "SensingError",
    "Side",
    "TagNotSeenError",
    "UndefinedCopError",
    "average_raw",
    "cells_in_frame",
    "cop",
    "cop_both_shoes",
    "cop_shoe",
    "default_rig",
    "detect_tags",
    "floating_base",
    "foot_poses",
    "forces_from_raw",
    "grf",
    "grf_per_side",
    "load_rig",
    "loaded_sides",
    "measure",
    "measurement_to_dict",
    "pose_in_base",
    "refine_corners_edges",
    "shoe_forces",
    "tag_pose",
    "validate_calibration",
]
