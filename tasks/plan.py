"""A resolved plan: what the tree builder consumes.

A task file (YAML, see :mod:`tasks.schema`) uses named parameters, includes,
repetition and mirrored transitions.  :func:`tasks.loader.resolve` turns it,
with the values measured at start, into a :class:`Plan`: a flat list of
:class:`TransitionSpec` with plain numbers only.  Nothing here knows YAML.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from sensing.rig import Side

__all__ = [
    "CalibrationSpec",
    "ConvergenceSpec",
    "HardwareChangeSpec",
    "MirrorRule",
    "Objective",
    "OptimizerSpec",
    "Plan",
    "PlanStep",
    "TransitionSpec",
]

OptimizerKind = Literal["gradient_descent", "armijo", "levenberg_marquardt"]


@dataclass(frozen=True)
class Objective:
    """Targets of one transition, in the floating base of ``base_side``.

    ``cop_target_m`` is [x, y] or None (no CoP term).  ``feet_targets`` maps a
    side to [x, y, z, alpha, beta, gamma]; a side absent from it has no term.
    ``w_c`` (2 weights, 1/m^2) and ``w_p`` (6 weights: 1/m^2 for x, y, z and
    1/rad^2 for the angles) weight Eq. 1.
    """

    base_side: Side
    cop_target_m: tuple[float, float] | None
    feet_targets: dict[Side, tuple[float, float, float, float, float, float]]
    w_c: tuple[float, float]
    w_p: tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class OptimizerSpec:
    """Update rule. ``step`` is eta of q <- q - eta * grad f (rad^2 per cost unit).

    Armijo: start at ``step``, shrink by ``armijo_shrink`` until
    f(q - t g) <= f(q) - ``armijo_c`` * t * |g|^2, at most ``armijo_max_trials``.

    Levenberg-Marquardt: the same probes give a finite-difference Jacobian J
    of the weighted residual r (f = 1/2 r.r); the step solves
    (J^T J + lambda diag(J^T J)) d = -J^T r.  lambda starts at ``lm_damping``
    and adapts: x4 after an update that raised f, /3 after one that lowered it.
    ``step`` is unused by it.
    """

    kind: OptimizerKind = "gradient_descent"
    step: float = 1.0
    armijo_c: float = 1e-4
    armijo_shrink: float = 0.5
    armijo_max_trials: int = 4
    lm_damping: float = 0.01


@dataclass(frozen=True)
class ConvergenceSpec:
    """Stop when f < ``cost_threshold``, or when two consecutive costs differ by
    less than ``min_improvement``, or after ``max_updates`` updates."""

    cost_threshold: float
    min_improvement: float
    max_updates: int


@dataclass(frozen=True)
class MirrorRule:
    """Left/right symmetry of joint names: how to mirror a posture.

    A joint named ``left_prefix + X`` maps to ``right_prefix + X`` and back;
    joints whose suffix X is in ``negate`` change sign (roll and yaw joints).
    """

    left_prefix: str = "L"
    right_prefix: str = "R"
    negate: tuple[str, ...] = ("HipRoll", "AnkleRoll", "ShoulderRoll", "ElbowYaw",
                               "ElbowRoll", "WristYaw", "HeadYaw")


@dataclass(frozen=True)
class TransitionSpec:
    """One posture transition searched by the model-free method.

    ``start_from``: None (start where the robot is), or the name of a stored
    transition whose final posture is replayed first, mirrored when
    ``mirror`` is True.  The search then refines from there (a warm start).
    """

    name: str
    joints: tuple[str, ...]
    objective: Objective
    perturbation_rad: float
    max_step_rad: float
    optimizer: OptimizerSpec
    convergence: ConvergenceSpec
    start_from: str | None = None
    mirror: bool = False
    step_index: int = 0
    planned_advance_m: float = 0.0


@dataclass(frozen=True)
class CalibrationSpec:
    """A calibration phase of a task (MFSC), see :mod:`behaviours.calibration`."""

    kind: Literal["record_reference", "replay", "fit"]
    source: str = ""
    samples_per_posture: int = 20
    test_fraction: float = 0.3
    weights: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class HardwareChangeSpec:
    """A pause for the operator to change the hardware (e.g. mount a payload,
    swap a shoe) before the task goes on; ``description`` says what to do."""

    description: str


@dataclass(frozen=True)
class PlanStep:
    """One entry of a plan: a transition, a calibration phase or a hardware change.

    Exactly one field is set.
    """

    transition: TransitionSpec | None = None
    calibration: CalibrationSpec | None = None
    hardware_change: HardwareChangeSpec | None = None


@dataclass(frozen=True)
class Plan:
    """A fully resolved task: everything numeric, ready to become a tree."""

    name: str
    source: str
    steps: tuple[PlanStep, ...]
    start_posture: dict[str, float] = field(default_factory=dict)
    mirror_rule: MirrorRule = field(default_factory=MirrorRule)
    parameters: dict[str, float] = field(default_factory=dict)
    planned_distance_m: float = 0.0
    description: str = ""
    #: driver name -> {KEY: VALUE} defaults; the CLI merges --driver-opt over them.
    driver_options: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def transitions(self) -> tuple[TransitionSpec, ...]:
        return tuple(s.transition for s in self.steps if s.transition is not None)
