"""The sensor layout of a rig: everything the model-free controller may know.

A model-free controller knows no link length, mass or inertia.  It does know
how its *sensors* are laid out, because a user measured that when building the
rig (and it is printed on the shoe drawings):

- where each of the 8 load cells sits in its shoe frame, and each cell's
  nominal affine calibration ``f = a * S + b``;
- the outline of each shoe plate (for the support polygon and for plots);
- each AprilTag's id, edge length and pose in the frame it is mounted on
  (the world tag on the bench, one tag on each shoe);
- the camera's intrinsics.

Frames.  The *world* frame is the world tag's frame, as OpenCV's ArUco module
defines it for ``SOLVEPNP_IPPE_SQUARE``: origin at the tag centre, x towards
the tag image's right edge, y towards its top edge, z out of the tag.  A rig
lays the world tag flat on the bench with its right edge pointing the way the
robot walks, so world x is forward, y left, z up.  A *shoe* frame has its
origin at the centre of the shoe's load-cell rectangle on the floor plane
(z = 0 is the contact plane), x forward along the foot, y left, z up.

Cell order is fixed: cells 0-3 are the left shoe, 4-7 the right shoe, each
shoe in the order front-left, front-right, rear-left, rear-right.

The layout is data (YAML validated by pydantic); the simulated rig ships as
``sensing/rigs/sim_nao_v6.yaml`` and the sim driver builds its shoes from it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from proprio.errors import UserError

__all__ = [
    "CELLS_PER_SHOE",
    "CELL_NAMES",
    "N_CELLS",
    "SIDES",
    "CameraIntrinsics",
    "CellLayout",
    "RigError",
    "RigLayout",
    "ShoeLayout",
    "Side",
    "TagMount",
    "default_rig",
    "load_rig",
]

Side = Literal["left", "right"]
SIDES: tuple[Side, Side] = ("left", "right")
CELLS_PER_SHOE = 4
N_CELLS = 2 * CELLS_PER_SHOE
CELL_NAMES: tuple[str, ...] = ("front_left", "front_right", "rear_left", "rear_right")

_RIG_DIR = Path(__file__).resolve().parent / "rigs"


class RigError(UserError, ValueError):
    """A rig file is missing, malformed or physically inconsistent."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class CellLayout(_Strict):
    """One load cell: position in its shoe frame and nominal calibration."""

    name: str
    position_m: tuple[float, float] = Field(description="[x, y] in the shoe frame, metres")
    a_n_per_v: float = Field(description="nominal gain a of f = a*S + b, N/V")
    b_n: float = Field(description="nominal offset b of f = a*S + b, N")

    @field_validator("a_n_per_v")
    @classmethod
    def _gain_nonzero(cls, v: float) -> float:
        if not np.isfinite(v) or v == 0.0:
            raise ValueError(f"gain must be finite and non-zero, got {v}")
        return v


class TagMount(_Strict):
    """An AprilTag (36h11) and where it is mounted.

    ``position_m`` and ``rpy_rad`` give the tag frame in its mount frame (the
    world frame for the bench tag, the shoe frame for a shoe tag), with
    R = Rz(yaw) Ry(pitch) Rx(roll).
    """

    id: int = Field(ge=0, le=586)
    size_m: float = Field(gt=0.0, description="black-square edge length, metres")
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def matrix(self) -> np.ndarray:
        """4x4 homogeneous pose of the tag frame in its mount frame."""
        from proprio.sensing.transforms import pose_matrix

        return pose_matrix(np.asarray(self.position_m), np.asarray(self.rpy_rad))


class ShoeLayout(_Strict):
    """One force-sensing shoe: 4 cells, the plate outline and its tag."""

    cells: tuple[CellLayout, CellLayout, CellLayout, CellLayout]
    outline_m: tuple[tuple[float, float], ...] = Field(
        description="plate outline polygon in the shoe frame, counter-clockwise, metres"
    )
    tag: TagMount

    def cell_positions(self) -> np.ndarray:
        """(4, 2) cell positions in the shoe frame."""
        return np.array([c.position_m for c in self.cells], dtype=float)


class CameraIntrinsics(_Strict):
    """Pinhole intrinsics in OpenCV's convention (pixel centres at integers)."""

    width_px: int = Field(gt=0)
    height_px: int = Field(gt=0)
    fx: float = Field(gt=0)
    fy: float = Field(gt=0)
    cx: float
    cy: float
    dist: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


class RigLayout(_Strict):
    """The whole sensor layout of one rig."""

    name: str
    left: ShoeLayout
    right: ShoeLayout
    world_tag: TagMount
    camera: CameraIntrinsics

    def shoe(self, side: Side) -> ShoeLayout:
        return self.left if side == "left" else self.right

    def nominal_calibration(self) -> np.ndarray:
        """(8, 2) nominal [a, b] per cell, in the fixed cell order."""
        cells = self.left.cells + self.right.cells
        return np.array([[c.a_n_per_v, c.b_n] for c in cells], dtype=float)

    def cell_positions(self) -> np.ndarray:
        """(8, 2) cell positions, each in its own shoe frame."""
        return np.vstack([self.left.cell_positions(), self.right.cell_positions()])

    def tag_ids(self) -> dict[str, int]:
        return {"world": self.world_tag.id, "left": self.left.tag.id, "right": self.right.tag.id}


def load_rig(path: str | Path) -> RigLayout:
    """Read and validate a rig YAML file; errors name the file and the field."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise RigError(f"{path}: cannot read rig file ({exc.strerror})") from exc
    except yaml.YAMLError as exc:
        raise RigError(f"{path}: not valid YAML: {exc}") from exc
    try:
        return RigLayout.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"]) or "<top level>"
        value = first.get("input")
        raise RigError(f"{path}: field '{loc}': {first['msg']} (value: {value!r})") from exc


def default_rig() -> RigLayout:
    """The simulated NAO V6 rig shipped with proprio."""
    return load_rig(_RIG_DIR / "sim_nao_v6.yaml")
