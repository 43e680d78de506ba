"""The driver contract: what a real robot (or the simulator) offers the controller.

A driver gives exactly what a NAO on a bench gives a model-free controller:
joint names and limits, measured joint angles, a quasi-static posture command,
raw load-cell voltages, camera frames, a tilt reading for fall detection, and
its own clock.  It never gives link lengths, masses or contact forces; the
simulator's ground truth lives behind ``SimDriver.simulator_ground_truth()``,
which only tests and benchmarks call.

Time: every timestamp and timeout here is *driver* time (simulated seconds in
the simulator, wall-clock on a robot).  Behaviours read time from
``Driver.now()``, never from ``time.time()``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from proprio.sensing.rig import RigLayout

__all__ = [
    "CameraFrame",
    "Driver",
    "DriverError",
    "DriverOptionError",
    "ImuSample",
    "JointLimit",
    "JointLimitError",
    "LoadCellSample",
    "Move",
    "RobotConnectionError",
    "SettleReport",
    "driver_postures",
    "wait_until_settled",
]

#: Default bounded joint speed for quasi-static moves (rad/s).
DEFAULT_MAX_SPEED_RAD_S = 0.5
#: Default time a posture command may take to settle (s, driver time).
DEFAULT_SETTLE_TIMEOUT_S = 3.0


class DriverError(RuntimeError):
    """A driver cannot do what was asked (base class of driver failures)."""


class DriverOptionError(DriverError, ValueError):
    """An unknown driver option, or a bad value for one; the message names it."""


class JointLimitError(DriverError, ValueError):
    """A command names an unknown joint or lies outside the joint's limits."""


class RobotConnectionError(DriverError):
    """The robot is unreachable, refused the login, or the connection was lost."""


@dataclass(frozen=True)
class JointLimit:
    """Limits of one joint as the robot reports them."""

    name: str
    lower_rad: float
    upper_rad: float
    max_velocity_rad_s: float

    def contains(self, q: float, tol: float = 1e-9) -> bool:
        return self.lower_rad - tol <= q <= self.upper_rad + tol

    def clip(self, q: float) -> float:
        return float(min(max(q, self.lower_rad), self.upper_rad))


@dataclass(frozen=True)
class SettleReport:
    """How a quasi-static posture command ended.

    ``settled`` is False when the timeout ran out first; ``reason`` says why
    ("settled", "timeout", "fallen", ...).  Durations are driver time.
    """

    settled: bool
    reason: str
    move_s: float
    settle_s: float
    max_joint_error_rad: float
    max_joint_error_name: str = ""


@dataclass(frozen=True)
class LoadCellSample:
    """Raw readings of the 8 load cells (volts), in the rig's cell order."""

    t: float
    raw_v: np.ndarray  # shape (8,)


@dataclass(frozen=True)
class CameraFrame:
    """One camera image (H x W x 3, uint8, RGB) and its driver timestamp."""

    t: float
    image: np.ndarray


@dataclass(frozen=True)
class ImuSample:
    """Torso tilt as NAO's inertial unit reports it (AngleX, AngleY), radians."""

    t: float
    roll_rad: float
    pitch_rad: float
    extra: dict[str, float] = field(default_factory=dict)


class Move(Protocol):
    """A posture command in progress (returned by ``Driver.begin_move``).

    ``poll()`` lets the robot progress (the simulator steps physics for a short
    slice of driver time, about 0.1 s; a real robot is just read) and returns
    None while moving or settling, then the final :class:`SettleReport`, which
    it keeps returning.  ``cancel()`` stops where the robot is and holds.
    """

    def poll(self) -> SettleReport | None: ...

    def cancel(self) -> None: ...


def wait_until_settled(move: Move) -> SettleReport:
    """Poll ``move`` until it reports: the blocking form every driver's ``move_to`` uses."""
    while (report := move.poll()) is None:
        pass
    return report


def driver_postures(driver: object) -> Mapping[str, Mapping[str, float]]:
    """The robot's named postures (name -> joint -> rad), or none.

    ``postures()`` is optional in the protocol: a driver that offers it
    (the simulator, a NAO) lets task files say ``start_posture: stand``.
    """
    postures = getattr(driver, "postures", None)
    return {} if postures is None else postures()


@runtime_checkable
class Driver(Protocol):
    """What every driver implements (the simulator, a real NAO over libqi)."""

    name: str

    def joint_names(self) -> tuple[str, ...]:
        """All joints the robot has, in the robot's order."""

    def joint_limits(self) -> Mapping[str, JointLimit]:
        """Limits per joint name, as the robot reports them."""

    def rig(self) -> RigLayout:
        """The sensor layout (load-cell positions, tags, camera intrinsics)."""

    # Optional: ``postures() -> Mapping[str, Mapping[str, float]]``, the robot's
    # named postures (``stand``); see :func:`driver_postures`.

    def read_joints(self) -> dict[str, float]:
        """Measured joint angles (rad)."""

    def begin_move(
        self,
        targets: Mapping[str, float],
        *,
        max_speed_rad_s: float = DEFAULT_MAX_SPEED_RAD_S,
        timeout_s: float = DEFAULT_SETTLE_TIMEOUT_S,
    ) -> Move:
        """Start a quasi-static command (see ``move_to``) and return at once.

        Validation (unknown joint, target beyond limits -> JointLimitError)
        happens here, before anything moves.
        """

    def move_to(
        self,
        targets: Mapping[str, float],
        *,
        max_speed_rad_s: float = DEFAULT_MAX_SPEED_RAD_S,
        timeout_s: float = DEFAULT_SETTLE_TIMEOUT_S,
    ) -> SettleReport:
        """Blocking form of ``begin_move``: poll until it reports.

        Quasi-static command: interpolate the named joints to ``targets`` at a
        bounded speed, then wait until joints and load cells are steady.

        Joints not named keep their current command.  Raises JointLimitError
        (before moving anything) for an unknown joint or a target outside the
        limits.  Blocks until settled or ``timeout_s`` (driver time) after the
        interpolation ended.
        """

    def read_load_cells(self) -> LoadCellSample:
        """One timestamped reading of the 8 raw load-cell voltages."""

    def capture(self) -> CameraFrame:
        """One camera frame."""

    def read_imu(self) -> ImuSample:
        """Torso tilt, for fall detection."""

    def now(self) -> float:
        """Driver time in seconds."""

    def wait(self, seconds: float) -> None:
        """Let ``seconds`` of driver time pass, holding the current command."""

    def hardware_change(self, description: str) -> None:
        """The rig's hardware changes now (a repair, a payload mounted).

        Calibration tasks call this between recording the reference and
        replaying it.  The simulator applies the world options
        ``loadcell_drift`` / ``payload_kg`` here when ``hardware_change=on_request``;
        a real robot asks the operator and waits.
        """

    def close(self) -> None:
        """Leave the robot in a safe state and release resources."""
