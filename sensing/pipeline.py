"""One measurement: raw load-cell voltages + one image + the rig -> :class:`Measurement`.

This is where the two sensors meet.  Vision gives each shoe's pose; the rig
gives each cell's position in its shoe; together they put every cell in the
floating base, where Eq. 2 turns the calibrated forces into the CoP the cost
compares with its target.  Cells of a lifted shoe are projected onto the floor
plane (their load is ~0, so they hardly move the CoP, but Eq. 2 stays the
single formula for single and double support).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from proprio.contracts import N_CELLS, SIDES, RigLayout, Side
from proprio.sensing.clearance import shoe_gap_m
from proprio.sensing.loadcells import (
    average_raw,
    cop_both_shoes,
    forces_from_raw,
    grf,
    grf_per_side,
    shoe_slice,
    validate_calibration,
)
from proprio.sensing.measurement import Measurement, UndefinedCopError
from proprio.sensing.transforms import invert, transform_points
from proprio.sensing.vision import (
    DEFAULT_CORNER_REFINEMENT,
    CameraImage,
    CornerRefinement,
    floating_base,
    foot_poses,
    pose_in_base,
)

__all__ = ["cells_in_frame", "measure", "measurement_to_dict"]


def cells_in_frame(
    rig: RigLayout, feet_world: dict[Side, np.ndarray], T_world_frame: np.ndarray
) -> np.ndarray:
    """(8, 2) cell positions, each moved by its shoe's pose, in a frame's floor plane.

    ``T_world_frame`` is the target frame in the world (identity for the world
    frame itself, the floating base for the cost).  The z coordinate is
    dropped: the CoP lives on the floor plane.
    """
    T_frame_world = invert(np.asarray(T_world_frame, dtype=float))
    cells = np.empty((N_CELLS, 2))
    for side in SIDES:
        T_frame_shoe = T_frame_world @ feet_world[side]
        cells[shoe_slice(side)] = transform_points(T_frame_shoe, rig.shoe(side).cell_positions())[
            :, :2
        ]
    return cells


def measure(
    raw_v: np.ndarray,
    image: CameraImage,
    rig: RigLayout,
    calibration: np.ndarray,
    base_side: Side,
    t: float = 0.0,
    *,
    refinement: CornerRefinement = DEFAULT_CORNER_REFINEMENT,
) -> Measurement:
    """Build a :class:`Measurement` from ``(k, 8)`` (or ``(8,)``) raw voltages and one image.

    ``image`` is the full RGB frame or the regions of interest read out of it
    (:func:`~proprio.sensing.vision.foot_poses` takes either).

    The k readings are averaged (the noise filter) before calibration; since
    the calibration is affine this equals averaging the forces.  The CoP is
    Eq. 2 over all 8 cells; when the shoes carry (almost) no load it is None
    and ``cop_undefined_reason`` says why.  A needed tag that is not seen
    raises :class:`~proprio.sensing.measurement.TagNotSeenError`: without the shoe
    poses there is no measurement at all.
    """
    if base_side not in SIDES:
        raise ValueError(f"base_side must be one of {SIDES}, got {base_side!r}")
    raw_arr = np.asarray(raw_v, dtype=float)
    raw = average_raw(raw_arr)
    cal = validate_calibration(calibration)
    forces = forces_from_raw(raw, cal)

    obs = foot_poses(image, rig, refinement)
    T_world_base = floating_base(obs.feet_world[base_side])
    feet_base = {side: pose_in_base(T_world_base, obs.feet_world[side]) for side in SIDES}
    cells_base = cells_in_frame(rig, obs.feet_world, T_world_base)
    cells_world = cells_in_frame(rig, obs.feet_world, np.eye(4))

    cop_base: np.ndarray | None
    cop_world: np.ndarray | None
    reason: str | None = None
    try:
        cop_base = cop_both_shoes(forces, cells_base)
        cop_world = cop_both_shoes(forces, cells_world)
    except UndefinedCopError as exc:
        cop_base = cop_world = None
        reason = str(exc)

    extra: dict[str, float] = {"raw_samples": float(1 if raw_arr.ndim == 1 else raw_arr.shape[0])}
    if raw_arr.ndim == 2 and raw_arr.shape[0] > 1:
        extra["raw_std_max_v"] = float(raw_arr.std(axis=0, ddof=1).max())
    for name, err in obs.reprojection_px.items():
        extra[f"reprojection_px_{name}"] = err

    return Measurement(
        t=float(t),
        raw_v=raw,
        forces_n=forces,
        grf_n=float(grf(forces)),
        grf_side_n=grf_per_side(forces),
        feet_world=obs.feet_world,
        base_side=base_side,
        feet_base=feet_base,
        cop_base=cop_base,
        cop_world=cop_world,
        cells_base=cells_base,
        tags_detected=obs.tags_detected,
        cop_undefined_reason=reason,
        extra=extra,
        # how far apart the shoe plates are: pressed together, a foot cannot slide
        shoe_gap_m=shoe_gap_m(rig, obs.feet_world),
    )


def _floats(a: np.ndarray | None) -> Any:
    return None if a is None else np.asarray(a, dtype=float).tolist()


def measurement_to_dict(m: Measurement) -> dict[str, Any]:
    """JSON-friendly form (lists, floats, None for an undefined CoP) for probes and logs."""
    return {
        "t": float(m.t),
        "raw_v": _floats(m.raw_v),
        "forces_n": _floats(m.forces_n),
        "grf_n": float(m.grf_n),
        "grf_side_n": {side: float(v) for side, v in m.grf_side_n.items()},
        "feet_world": {side: _floats(T) for side, T in m.feet_world.items()},
        "base_side": m.base_side,
        "feet_base": {side: _floats(p) for side, p in m.feet_base.items()},
        "cop_base": _floats(m.cop_base),
        "cop_world": _floats(m.cop_world),
        "cop_undefined_reason": m.cop_undefined_reason,
        "cells_base": _floats(m.cells_base),
        "tags_detected": [int(i) for i in m.tags_detected],
        "shoe_gap_m": None if m.shoe_gap_m is None else float(m.shoe_gap_m),
        "extra": {k: float(v) for k, v in m.extra.items()},
    }
