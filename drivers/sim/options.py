"""World options of the simulated rig: parsing, validation and documentation.

Options arrive as ``KEY=VALUE`` strings from the CLI (``--driver-option``) or
as Python values from code; both go through :func:`parse_options`, which
rejects unknown keys and bad values with a :class:`DriverOptionError` that
names the option, the value, and what is allowed.

How drift is drawn (``loadcell_drift = d``), so tests and calibration
benchmarks can reason about it: with ``u, v ~ U(-1, 1)`` (8 each, from
``numpy.random.default_rng([seed, DRIFT_STREAM])``),

    a_true[i] = a_nom[i] * (1 + d * u[i])
    b_true[i] = b_nom[i] + d * v[i] * DRIFT_REFERENCE_LOAD_N

``DRIFT_REFERENCE_LOAD_N`` is about one eighth of the robot's weight, the load
a cell typically carries in double support, so ``d`` reads as "relative error
of a typical reading" for both gain and offset.

Body perturbations make the robot one the controller has never seen (it
never reads them; only the simulated world changes): ``joint_offset_std_rad``
draws one encoder bias per leg joint, ``b ~ N(0, std)`` (from
``numpy.random.default_rng([seed, BODY_STREAM])``, in the order of the
robot's ``leg_joints``), so ``read_joints`` reports ``q_true + b`` and a
command ``q`` drives the joint to ``q - b``; ``servo_kp_scale`` scales every
servo's stiffness; ``backlash_rad`` is the play of each leg servo (it pushes
only once its joint is more than half the play off the command);
``link_scale`` scales the thigh and shank lengths; ``com_offset_m`` moves the
torso's centre of mass.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

from proprio.contracts import DriverOptionError
from proprio.drivers.sim.model import DEFAULT_TIMESTEP_S
from proprio.drivers.sim.robot import DEFAULT_ROBOT, known_robots, load_robot

__all__ = [
    "BODY_STREAM",
    "CAMERA_NOISE_STREAM",
    "DRIFT_REFERENCE_LOAD_N",
    "DRIFT_STREAM",
    "HARDWARE_CHANGE_MODES",
    "LOADCELL_NOISE_STREAM",
    "MAX_TIMESTEP_S",
    "MIN_TIMESTEP_S",
    "PAYLOAD_AT_MODES",
    "SimOptions",
    "options_help",
    "parse_options",
]

#: Offset drift scale (N): ~1/8 of the NAO's weight (5.5 kg * 9.81 / 8).
DRIFT_REFERENCE_LOAD_N = 6.5
#: Random-stream tags under the seed: independent streams, so e.g. changing
#: the camera noise never changes the drawn drift.
DRIFT_STREAM = 1
LOADCELL_NOISE_STREAM = 2
CAMERA_NOISE_STREAM = 3
BODY_STREAM = 4
#: Largest accepted backlash (rad): beyond ~6 deg of play a servo is broken.
MAX_BACKLASH_RAD = 0.1
#: Accepted segment-length scales: a robot of the same build, not another one.
LINK_SCALE_RANGE = (0.8, 1.2)
#: Largest accepted torso centre-of-mass offset (m).
MAX_COM_OFFSET_M = 0.05
#: Largest accepted physics step (s): beyond it the stiff servos go unstable.
MAX_TIMESTEP_S = 0.004
#: Smallest accepted physics step (s): below it a search gets too slow to be useful.
MIN_TIMESTEP_S = 0.0002

#: Friction of the shoe pads on the bench (coefficient).
DEFAULT_SHOE_FRICTION = 1.0

HardwareChangeMode = Literal["start", "on_request"]
HARDWARE_CHANGE_MODES: tuple[str, ...] = ("start", "on_request")
#: When the payload is mounted: with the hardware change (whenever
#: ``hardware_change`` says that is) or at start, before anything is measured.
#: ``payload_at=start`` + ``hardware_change=on_request`` is the MFSC scenario:
#: the reference is recorded with the payload already on the robot and only
#: the load cells change at the hardware change (see sensing.calibration).
PayloadAt = Literal["hardware_change", "start"]
PAYLOAD_AT_MODES: tuple[str, ...] = ("hardware_change", "start")


@dataclass(frozen=True)
class SimOptions:
    """Validated world options (units in the names)."""

    seed: int = 0
    payload_kg: float = 0.0
    payload_body: str = "Head"
    mass_scale: float = 1.0
    loadcell_noise_n: float = 0.05
    loadcell_drift: float = 0.0
    camera_noise: float = 0.0
    shoe_friction: float = DEFAULT_SHOE_FRICTION
    hardware_change: HardwareChangeMode = "start"
    timestep: float = DEFAULT_TIMESTEP_S
    payload_at: PayloadAt = "hardware_change"
    robot: str = DEFAULT_ROBOT
    joint_offset_std_rad: float = 0.0
    servo_kp_scale: float = 1.0
    backlash_rad: float = 0.0
    link_scale: float = 1.0
    com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class _OptionDoc:
    parse: Callable[[str, Any], Any]
    help: str


def _fail(key: str, value: Any, why: str) -> DriverOptionError:
    return DriverOptionError(f"sim option {key}={value!r}: {why}")


def _as_float(key: str, value: Any) -> float:
    if isinstance(value, bool):
        raise _fail(key, value, "expected a number")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise _fail(key, value, "expected a number") from None
    if not math.isfinite(x):
        raise _fail(key, value, "expected a finite number")
    return x


def _int(key: str, value: Any) -> int:
    if isinstance(value, bool):
        raise _fail(key, value, "expected an integer")
    if isinstance(value, int):
        x = value
    else:
        try:
            x = int(str(value).strip(), 10)
        except ValueError:
            raise _fail(key, value, "expected an integer") from None
    if x < 0:
        raise _fail(key, value, "expected an integer >= 0")
    return x


def _nonneg(key: str, value: Any) -> float:
    x = _as_float(key, value)
    if x < 0:
        raise _fail(key, value, "must be >= 0")
    return x


def _positive(key: str, value: Any) -> float:
    x = _as_float(key, value)
    if x <= 0:
        raise _fail(key, value, "must be > 0")
    return x


def _drift(key: str, value: Any) -> float:
    x = _nonneg(key, value)
    if x >= 1.0:
        raise _fail(key, value, "must be in [0, 1) (a gain may not reach zero)")
    return x


def _body(key: str, value: Any) -> str:
    """A body name; checked against the robot's bodies in :func:`parse_options`."""
    name = str(value).strip()
    if not name:
        raise _fail(key, value, "expected a body name")
    return name


def _robot(key: str, value: Any) -> str:
    name = str(value).strip()
    known = known_robots()
    if name not in known:
        raise DriverOptionError(f"unknown robot {name!r}; known robots: {', '.join(known)}")
    return name


def _backlash(key: str, value: Any) -> float:
    x = _nonneg(key, value)
    if x > MAX_BACKLASH_RAD:
        raise _fail(key, value, f"must be in [0, {MAX_BACKLASH_RAD}] rad")
    return x


def _link_scale(key: str, value: Any) -> float:
    x = _positive(key, value)
    lo, hi = LINK_SCALE_RANGE
    if not lo <= x <= hi:
        raise _fail(key, value, f"must be in [{lo}, {hi}]")
    return x


def _com_offset(key: str, value: Any) -> tuple[float, float, float]:
    """``D`` (forward, m) or ``x,y,z`` (m, the torso frame)."""
    parts = list(value) if isinstance(value, tuple | list) else str(value).split(",")
    if len(parts) == 1:
        parts = [parts[0], 0.0, 0.0]
    if len(parts) != 3:
        raise _fail(key, value, "expected D (forward, m) or x,y,z (m)")
    try:
        vec = tuple(_as_float(key, p) for p in parts)
    except DriverOptionError:
        raise _fail(key, value, "expected D (forward, m) or x,y,z (m)") from None
    if math.hypot(*vec) > MAX_COM_OFFSET_M:
        raise _fail(key, value, f"the offset must be at most {MAX_COM_OFFSET_M} m long")
    return vec  # type: ignore[return-value]


def _mode(key: str, value: Any) -> str:
    mode = str(value).strip()
    if mode not in HARDWARE_CHANGE_MODES:
        raise _fail(key, value, f"expected one of {', '.join(HARDWARE_CHANGE_MODES)}")
    return mode


def _payload_at(key: str, value: Any) -> str:
    mode = str(value).strip()
    if mode not in PAYLOAD_AT_MODES:
        raise _fail(key, value, f"expected one of {', '.join(PAYLOAD_AT_MODES)}")
    return mode


def _timestep(key: str, value: Any) -> float:
    x = _positive(key, value)
    if not MIN_TIMESTEP_S <= x <= MAX_TIMESTEP_S:
        raise _fail(key, value, f"must be in [{MIN_TIMESTEP_S}, {MAX_TIMESTEP_S}] s")
    return x


_OPTIONS: dict[str, _OptionDoc] = {
    "robot": _OptionDoc(
        _robot, f"robot name, default {DEFAULT_ROBOT}: which robot stands on the rig (see below)"
    ),
    "seed": _OptionDoc(
        _int, "int >= 0, default 0: seeds noise, drift and encoder biases, nothing else"
    ),
    "payload_kg": _OptionDoc(
        _nonneg, "kg >= 0, default 0: extra mass rigidly mounted at payload_body's CoM"
    ),
    "payload_body": _OptionDoc(
        _body, "body name, default Head: where the payload is mounted (the robot's bodies below)"
    ),
    "mass_scale": _OptionDoc(
        _positive, "> 0, default 1: scales every link mass and inertia (not the shoes)"
    ),
    "loadcell_noise_n": _OptionDoc(
        _nonneg, "N >= 0, default 0.05: Gaussian force noise std of each cell reading"
    ),
    "loadcell_drift": _OptionDoc(
        _drift,
        "[0, 1), default 0: relative drift d of each cell; "
        f"a = a_nom*(1+d*u), b = b_nom + d*v*{DRIFT_REFERENCE_LOAD_N} N, u,v ~ U(-1,1) from seed",
    ),
    "shoe_friction": _OptionDoc(
        _positive,
        f"> 0, default {DEFAULT_SHOE_FRICTION}: sliding friction coefficient of the shoes' "
        "load-cell pads on the bench (a double-support step slides the free foot)",
    ),
    "camera_noise": _OptionDoc(
        _nonneg, "std >= 0 on the 0-255 scale, default 0: Gaussian pixel noise on camera frames"
    ),
    "hardware_change": _OptionDoc(
        _mode,
        "start | on_request, default start: when payload and drift take effect "
        "(on_request: at the first hardware_change() call)",
    ),
    "timestep": _OptionDoc(
        _timestep,
        f"s in [{MIN_TIMESTEP_S}, {MAX_TIMESTEP_S}], default {DEFAULT_TIMESTEP_S}: physics step",
    ),
    "payload_at": _OptionDoc(
        _payload_at,
        "hardware_change | start, default hardware_change: when payload_kg is mounted "
        "(start: before anything is measured, so only the drift waits for hardware_change)",
    ),
    "joint_offset_std_rad": _OptionDoc(
        _nonneg,
        "rad >= 0, default 0: std of a fixed encoder bias b per leg joint, drawn from seed: "
        "read_joints reports q_true + b, and a command q drives the joint to q - b",
    ),
    "servo_kp_scale": _OptionDoc(
        _positive, "> 0, default 1: scales the stiffness kp of every position servo"
    ),
    "backlash_rad": _OptionDoc(
        _backlash,
        f"rad in [0, {MAX_BACKLASH_RAD}], default 0: play of each leg servo: it pushes with "
        "kp*(|e| - backlash/2) only once its joint is more than backlash/2 off the command",
    ),
    "link_scale": _OptionDoc(
        _link_scale,
        f"in [{LINK_SCALE_RANGE[0]}, {LINK_SCALE_RANGE[1]}], default 1: scales the thigh and "
        "shank lengths (knee and ankle offsets; masses stay)",
    ),
    "com_offset_m": _OptionDoc(
        _com_offset,
        f"D or x,y,z in m (length <= {MAX_COM_OFFSET_M}), default 0: moves the torso's centre "
        "of mass, D forward or x,y,z in the torso frame",
    ),
}


def parse_options(raw: Mapping[str, Any]) -> SimOptions:
    """Validate ``KEY=VALUE`` options (strings or Python values) into :class:`SimOptions`."""
    values: dict[str, Any] = {}
    for key, value in raw.items():
        if key not in _OPTIONS:
            known = ", ".join(_OPTIONS)
            raise DriverOptionError(f"unknown sim option {key}={value!r}; known options: {known}")
        values[key] = _OPTIONS[key].parse(key, value)
    opts = SimOptions(**values)
    bodies = load_robot(opts.robot).bodies
    if opts.payload_body not in bodies:
        raise _fail(
            "payload_body",
            opts.payload_body,
            f"unknown body of robot {opts.robot}; known bodies: {', '.join(bodies)}",
        )
    return opts


def options_help() -> str:
    """One line per option (``key: units, default: meaning``), then the robots."""
    lines = [f"{k}: {d.help}" for k, d in _OPTIONS.items()]
    lines.append("robots (robot=NAME):")
    for name in known_robots():
        robot = load_robot(name)
        lines.append(f"  {name}: {robot.summary}; bodies: {', '.join(robot.bodies)}")
    return "\n".join(lines)
