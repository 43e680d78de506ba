"""A resolved plan: what the tree builder consumes.

A task file (YAML, see :mod:`proprio.tasks.schema`) uses named parameters, includes,
repetition and mirrored transitions.  :func:`proprio.tasks.loader.resolve` turns it,
with the values measured at start, into a :class:`Plan`: a flat list of
:class:`TransitionSpec` with plain numbers only.  Nothing here knows YAML.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from proprio.contracts import Side
from proprio.sensing.noise import LoadCellAveraging
from proprio.tasks.optimizers import OptimizerSettingsBase

__all__ = [
    "CalibrationSpec",
    "ConvergenceSpec",
    "HardwareChangeSpec",
    "MirrorRule",
    "Objective",
    "Plan",
    "PlanStep",
    "GoalSpec",
    "ToleranceSpec",
    "TransitionSpec",
]


@dataclass(frozen=True)
class Objective:
    """Targets of one transition, in the floating base of ``base_side``.

    ``cop_target_m`` is [x, y] or None (no CoP term).  ``feet_targets`` maps a
    side to [x, y, z, alpha, beta, gamma]; a side absent from it has no term.
    ``w_c`` (2 weights, 1/m^2) and ``w_p`` (6 weights: 1/m^2 for x, y, z and
    1/rad^2 for the angles) weight Eq. 1.

    ``load_targets`` (an extension of Eq. 1, empty by default) maps a side to
    the fraction of the GRF its shoe should carry, weighted by ``w_load``.  In
    double support many force splits give the same CoP; "shift the weight
    onto the right foot" is only said by the split itself.

    ``torso_target_rad`` (another extension, None by default) is the torso's
    [roll, pitch] as the robot's inertial unit reports it, weighted by
    ``w_torso`` (1/rad^2).  With both feet down the searched joints are
    redundant (six pitch joints move one foot in x), and nothing else in
    Eq. 1 sees the torso lean, which then drifts from step to step.

    ``posture_targets`` (a third extension, empty by default) maps a joint to
    an angle (rad) its measured reading should stay near, weighted by
    ``w_posture`` (1/rad^2): the redundant leg joints of a double-support
    slide otherwise straighten the legs a little at every step (the knees
    went from 0.70 rad to ~0 over six steps in the simulated walk).

    ``min_shoe_gap_m`` (a fourth extension, None by default) is the gap the
    two shoe plates should keep, with the one-sided residual
    sqrt(w_clearance) * max(0, min_shoe_gap_m - gap) (1/m^2): a foot dragged
    against the other shoe hangs on it, and no probe of its leg moves it.
    """

    base_side: Side
    cop_target_m: tuple[float, float] | None
    feet_targets: dict[Side, tuple[float, float, float, float, float, float]]
    w_c: tuple[float, float]
    w_p: tuple[float, float, float, float, float, float]
    load_targets: dict[Side, float] = field(default_factory=dict)
    w_load: float = 0.0
    torso_target_rad: tuple[float, float] | None = None
    w_torso: tuple[float, float] = (0.0, 0.0)
    posture_targets: dict[str, float] = field(default_factory=dict)
    w_posture: float = 0.0
    min_shoe_gap_m: float | None = None
    w_clearance: float = 0.0


@dataclass(frozen=True)
class ToleranceSpec:
    """The goals in their own units: the search may stop once all of them hold.

    ``cop_mm``: |C - C_d|; ``foot_mm``: the largest foot position error;
    ``load``: every targeted shoe's |share - target|.  None: not checked.  A
    term the objective lacks is not checked either.
    """

    cop_mm: float | None = None
    foot_mm: float | None = None
    load: float | None = None


#: Goals of a transition when the task states none (mm, mm, share).
DEFAULT_GOAL_COP_MM = 5.0
DEFAULT_GOAL_FOOT_MM = 5.0
DEFAULT_GOAL_LOAD_SHARE = 0.05


@dataclass(frozen=True)
class GoalSpec:
    """What a transition must reach to succeed (:mod:`proprio.behaviours.goals`).

    Judged on its last base point, apart from the stopping rules:
    ``cop_mm``: |C - C_d|; ``foot_mm``: the largest foot position error;
    ``load``: every targeted shoe's |share - target|.  A term the objective
    lacks is not judged.
    """

    cop_mm: float = DEFAULT_GOAL_COP_MM
    foot_mm: float = DEFAULT_GOAL_FOOT_MM
    load: float = DEFAULT_GOAL_LOAD_SHARE


@dataclass(frozen=True)
class ConvergenceSpec:
    """Stop when f < ``cost_threshold``, or when the last base point meets every
    ``tolerance``, or when two consecutive costs differ by less than
    ``min_improvement`` or by less than ``min_relative_improvement`` times the
    cost, or after ``max_updates`` updates."""

    cost_threshold: float
    min_improvement: float
    max_updates: int
    tolerance: ToleranceSpec | None = None
    min_relative_improvement: float = 0.0


@dataclass(frozen=True)
class MirrorRule:
    """Left/right symmetry of joint names: how to mirror a posture.

    A joint named ``left_prefix + X`` maps to ``right_prefix + X`` and back;
    joints whose suffix X is in ``negate`` change sign (roll and yaw joints).
    """

    left_prefix: str = "L"
    right_prefix: str = "R"
    negate: tuple[str, ...] = (
        "HipRoll",
        "AnkleRoll",
        "ShoulderRoll",
        "ElbowYaw",
        "ElbowRoll",
        "WristYaw",
        "HeadYaw",
    )


@dataclass(frozen=True)
class TransitionSpec:
    """One posture transition searched by the model-free method.

    ``start_from``: None (start where the robot is), or the name of a stored
    transition whose final posture is replayed first, mirrored when
    ``mirror`` is True.  The search then refines from there (a warm start).
    ``warm_start`` says how it gets there: replaying the stored base points
    ("trajectory"), moving to the final posture ("final"), or not moving at
    all and refining with the stored model ("model").  ``coupled`` joints
    are moved with the searched joints they follow, never searched.
    """

    name: str
    joints: tuple[str, ...]
    objective: Objective
    perturbation_rad: float
    max_step_rad: float
    #: the update rule: one of the kinds of :mod:`proprio.tasks.optimizers`
    optimizer: OptimizerSettingsBase
    convergence: ConvergenceSpec
    start_from: str | None = None
    mirror: bool = False
    warm_start: Literal["trajectory", "final", "model"] = "trajectory"
    step_index: int = 0
    planned_advance_m: float = 0.0
    #: ``(follower, leader, ratio)``: joints that follow a searched joint
    #: (:mod:`proprio.behaviours.coupling`); followers are not in ``joints``.
    coupled: tuple[tuple[str, str, float], ...] = ()
    #: what the transition must reach to count as a success (judged, not a stopping rule)
    goals: GoalSpec = field(default_factory=GoalSpec)


@dataclass(frozen=True)
class CalibrationSpec:
    """A calibration phase of a task (MFSC), see :mod:`proprio.behaviours.calibration`."""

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
    #: the sensor's load-cell averaging (the task's ``sensing``); None: off.
    loadcell_averaging: LoadCellAveraging | None = None
    #: transition name -> quantities measured when it starts (parameters with
    #: ``at:``); the tree measures them there and the runner resolves again.
    measure_at: dict[str, tuple[str, ...]] = field(default_factory=dict)

    @property
    def transitions(self) -> tuple[TransitionSpec, ...]:
        return tuple(s.transition for s in self.steps if s.transition is not None)
