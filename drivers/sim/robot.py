"""Robot descriptions: which robot the simulator puts on the rig, as data.

A description (``drivers/sim/robots/NAME.yaml``, validated by pydantic) says
everything the simulator needs to put a robot model on the rig, and nothing
the controller may see beyond joint names, limits and named postures:

- ``model``: where the MJCF comes from (a file inside an installed Python
  package, found with :mod:`importlib.resources`, and the pip extra that
  installs it), or ``builtin: nao_v6`` for the model :mod:`.model` builds;
- ``rig``: the rig file (``sensing/rigs/NAME.yaml``) whose shoes, tags and
  camera the simulator adds to the model;
- ``joints``: the names task files use (the paper's NAO names: ``LHipRoll``,
  ``LKneePitch``, ...) mapped onto the model's joints with a sign and an
  offset, ``q_task = sign * q_model + offset``, and each joint's limits
  (rad, in the task's convention) and top speed (rad/s);
- ``feet``: the model bodies the shoes mount under, and the centre of each
  sole in its foot body's frame (the shoe frame sits under it, on the bench);
- ``torso`` / ``imu``: the body whose pose is the torso (fall test) and where
  the inertial unit sits;
- ``bodies``: rig names (``Head``, ``Torso``, ``LThigh``, ``LTibia``,
  ``LAnklePitch``, ...) for model bodies, so world options such as
  ``payload_body`` or ``link_scale`` mean the same on every robot;
- ``postures``: named postures (``stand``: where the robot is placed, and what
  ``start_posture: stand`` in a task file moves to);
- ``mirror``: the left/right rule of the joint names; the driver checks the
  model's joint axes against it, so a wrong sign in ``joints`` is refused;
- ``servos``: actuator settings where the model's own do not suit the rig.

Every error names the file, the field and the value (:class:`RobotError`).
"""

from __future__ import annotations

import importlib
import importlib.resources
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from proprio.contracts import DriverOptionError

__all__ = [
    "DEFAULT_ROBOT",
    "ROBOTS_PACKAGE",
    "FootMount",
    "ImuMount",
    "JointMap",
    "ModelSource",
    "RobotDescription",
    "RobotError",
    "ServoSettings",
    "known_robots",
    "load_description",
    "load_robot",
    "model_path",
]

#: The robot ``--driver sim`` simulates unless ``robot=...`` says otherwise.
DEFAULT_ROBOT = "nao_v6"
#: The package whose ``robots/`` folder holds the shipped descriptions.
ROBOTS_PACKAGE = "proprio.drivers.sim"


class RobotError(DriverOptionError):
    """A robot description is missing, malformed, or disagrees with its model."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


Sign = Literal[1, -1]
Vec3 = tuple[float, float, float]


class ModelSource(_Strict):
    """Where the robot's MJCF comes from: exactly one of ``builtin`` or ``package``."""

    builtin: Literal["nao_v6"] | None = Field(
        default=None, description="a model proprio builds itself (the NAO V6)"
    )
    package: str | None = Field(
        default=None, description="import name of the Python package that ships the MJCF"
    )
    path: str | None = Field(default=None, description="the MJCF file inside that package")
    extra: str | None = Field(
        default=None, description="proprio's pip extra that installs the package (e.g. robots)"
    )

    @model_validator(mode="after")
    def _one_source(self) -> ModelSource:
        if (self.builtin is None) == (self.package is None):
            raise ValueError("give exactly one of builtin or package")
        if self.package is not None and not self.path:
            raise ValueError("a package model needs its path inside the package")
        return self


class JointMap(_Strict):
    """One controller joint: ``q_task = sign * q_model + offset`` (rad)."""

    joint: str = Field(description="the model's joint name")
    sign: Sign = 1
    offset: float = 0.0
    limits: tuple[float, float] = Field(description="[lower, upper] in the task's convention, rad")
    max_velocity: float = Field(gt=0.0, description="top speed, rad/s")
    driven_by: str | None = Field(
        default=None,
        description="the controller joint whose motor drives this one (no motor of its "
        "own: the NAO's RHipYawPitch follows LHipYawPitch)",
    )

    @model_validator(mode="after")
    def _ordered(self) -> JointMap:
        lo, hi = self.limits
        if not lo < hi:
            raise ValueError(f"limits must be [lower, upper] with lower < upper, got {self.limits}")
        return self


class FootMount(_Strict):
    """Where a shoe mounts: a foot body and its sole centre in that body's frame (m)."""

    body: str
    sole_centre_m: Vec3 = Field(description="centre of the sole, in the foot body's frame")
    sole_size_m: tuple[float, float] = Field(description="sole length and width, m")


class ImuMount(_Strict):
    """The inertial unit: a body and a position in its frame (m)."""

    body: str
    position_m: Vec3 = (0.0, 0.0, 0.0)


class ServoSettings(_Strict):
    """Actuator settings applied to every motor of a mapped joint (model's own if left out)."""

    kp_nm_per_rad: Annotated[float, Field(gt=0.0)] | None = None
    kv_nm_s_per_rad: Annotated[float, Field(ge=0.0)] | None = None
    force_limit_nm: Annotated[float, Field(gt=0.0)] | None = None


class MirrorRule(_Strict):
    left_prefix: str = "L"
    right_prefix: str = "R"
    negate: tuple[str, ...] = ()


class RobotDescription(_Strict):
    """A robot on the rig (see the module docstring for every field)."""

    name: str
    summary: str = Field(description="one line for `proprio drivers sim`")
    model: ModelSource
    rig: str = Field(description="rig file name in sensing/rigs/, without .yaml")
    joints: dict[str, JointMap] = Field(min_length=1)
    feet: dict[Literal["left", "right"], FootMount]
    torso: str
    imu: ImuMount
    bodies: dict[str, str] = Field(default_factory=dict)
    postures: dict[str, dict[str, float]]
    mirror: MirrorRule = Field(default_factory=MirrorRule)
    servos: ServoSettings = Field(default_factory=ServoSettings)
    leg_joints: tuple[str, ...] = Field(
        description="the controller joints of the legs (body perturbations act on them)"
    )

    @model_validator(mode="after")
    def _consistent(self) -> RobotDescription:
        if set(self.feet) != {"left", "right"}:
            raise ValueError("feet needs both left and right")
        if "stand" not in self.postures:
            raise ValueError("postures needs 'stand' (where the robot is placed)")
        missing = [j for j in self.joints if j not in self.postures["stand"]]
        if missing:
            raise ValueError(f"postures.stand must give every joint; missing: {', '.join(missing)}")
        for name, posture in self.postures.items():
            for joint, q in posture.items():
                if joint not in self.joints:
                    raise ValueError(f"postures.{name}.{joint}: not a joint of this robot")
                lo, hi = self.joints[joint].limits
                if not lo <= q <= hi:
                    raise ValueError(
                        f"postures.{name}.{joint}: {q} outside the joint's limits [{lo}, {hi}]"
                    )
        for joint, spec in self.joints.items():
            if spec.driven_by is not None and spec.driven_by not in self.joints:
                raise ValueError(f"joints.{joint}.driven_by: {spec.driven_by!r} is not a joint")
        for joint in self.leg_joints:
            if joint not in self.joints:
                raise ValueError(f"leg_joints: {joint!r} is not a joint")
        for alias in ("Head", "Torso"):
            if alias not in self.bodies:
                raise ValueError(f"bodies needs {alias!r} (the default payload bodies)")
        return self

    def source_file(self) -> str:
        return f"drivers/sim/robots/{self.name}.yaml"


def known_robots() -> tuple[str, ...]:
    """The shipped robot descriptions, sorted (``robot=NAME`` choices)."""
    folder = importlib.resources.files(ROBOTS_PACKAGE) / "robots"
    return tuple(
        sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))
    )


def _first_error(exc: ValidationError) -> tuple[str, str, object]:
    first = exc.errors()[0]
    loc = ".".join(str(p) for p in first["loc"]) or "<top level>"
    msg = first["msg"].removeprefix("Value error, ")
    return loc, msg, first.get("input")


def load_description(path: str | Path) -> RobotDescription:
    """Read and validate one description file; errors name the file, field and value."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise RobotError(f"{path}: cannot read robot description ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise RobotError(f"{path}: not valid YAML: {exc}") from None
    try:
        robot = RobotDescription.model_validate(data)
    except ValidationError as exc:
        loc, msg, value = _first_error(exc)
        if isinstance(value, Mapping):
            raise RobotError(f"{path}: field '{loc}': {msg}") from None
        raise RobotError(f"{path}: field '{loc}': {msg} (value: {value!r})") from None
    if robot.name != path.stem:
        raise RobotError(
            f"{path}: field 'name': must be the file's name {path.stem!r} (value: {robot.name!r})"
        )
    return robot


def load_robot(name: str) -> RobotDescription:
    """The shipped description ``name``; an unknown name lists the known robots."""
    known = known_robots()
    if name not in known:
        raise RobotError(f"unknown robot {name!r}; known robots: {', '.join(known)}")
    resource = importlib.resources.files(ROBOTS_PACKAGE) / "robots" / f"{name}.yaml"
    with importlib.resources.as_file(resource) as path:
        return load_description(path)


def model_path(robot: RobotDescription) -> Path:
    """The MJCF file of a package model, located with importlib.resources.

    A missing package is one line that names the extra to install.
    """
    src = robot.model
    assert src.package is not None and src.path is not None
    try:
        importlib.import_module(src.package)
    except ImportError:
        extra = src.extra or "robots"
        raise RobotError(
            f"robot {robot.name!r} needs its model package {src.package!r}: "
            f"pip install -e '.[{extra}]'"
        ) from None
    resource = importlib.resources.files(src.package).joinpath(src.path)
    if not resource.is_file():
        raise RobotError(
            f"{robot.source_file()}: field 'model.path': no such file in package "
            f"{src.package!r} (value: {src.path!r})"
        )
    # Installed packages are plain folders: the MJCF's meshes sit beside it.
    return Path(str(resource))
