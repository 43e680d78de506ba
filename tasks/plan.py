"""A resolved plan: what the tree builder consumes.

A task file (YAML, see :mod:`proprio.tasks.schema`) uses named parameters, includes,
repetition and mirrored transitions.  :func:`proprio.tasks.loader.resolve` turns it,
with the values measured at start, into a :class:`Plan`: a flat list of
:class:`TransitionSpec` with plain numbers only.  Nothing here knows YAML.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Literal

from proprio.contracts import Side
from proprio.sensing.noise import LoadCellAveraging
from proprio.tasks.optimizers import OptimizerSettingsBase

if TYPE_CHECKING:
    from proprio.tasks.terms.cop import CopSpec
    from proprio.tasks.terms.feet import FeetSpec

__all__ = [
    "CalibrationSpec",
    "ConvergenceSpec",
    "GuardSpec",
    "HardwareChangeSpec",
    "MirrorRule",
    "Objective",
    "Plan",
    "PlanStep",
    "GoalSpec",
    "OnMiss",
    "RetrySpec",
    "Restart",
    "StanceSpec",
    "ToleranceSpec",
    "TransitionSpec",
]


@dataclass(frozen=True)
class Objective:
    """Targets of one transition, in the floating base of ``base_side``.

    ``terms`` maps a cost term's name to its spec: the targets and weights
    of that term (:mod:`proprio.tasks.terms`; the registry's order is the
    residual's).  The core terms are Eq. 1's: ``cop`` (the CoP target
    [x, y] and its weights) and ``feet`` (each targeted side's
    [x, y, z, alpha, beta, gamma] and the six weights); the plug-ins add
    ``load`` (the share of the GRF a shoe should carry), ``torso`` (the
    inertial unit's [roll, pitch]), ``posture`` (joint angles to stay near)
    and ``clearance`` (the gap the shoe plates should keep).  A term absent
    from ``terms`` adds nothing to the cost.
    """

    base_side: Side
    terms: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def of(cls, base_side: Side, *specs: Any) -> Objective:
        """An objective with ``specs`` (each names its term: ``CopSpec.term == "cop"``)."""
        return cls(base_side=base_side, terms={spec.term: spec for spec in specs})

    def term(self, name: str) -> Any | None:
        """The spec of term ``name``, or None when the objective lacks it."""
        return self.terms.get(name)

    @property
    def cop(self) -> CopSpec | None:
        """The CoP term's spec, or None (no CoP term)."""
        return self.terms.get("cop")

    @property
    def feet(self) -> FeetSpec | None:
        """The foot-pose term's spec, or None (no foot targeted)."""
        return self.terms.get("feet")

    @property
    def cop_target_m(self) -> tuple[float, float] | None:
        """C_d [x, y] (m), or None without a CoP term."""
        return None if self.cop is None else self.cop.target_m

    @property
    def feet_targets(self) -> Mapping[Side, tuple[float, float, float, float, float, float]]:
        """Side -> P_d [x, y, z, alpha, beta, gamma]; a side absent has no term."""
        return {} if self.feet is None else self.feet.targets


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


#: Where a retry searches from: where the missed attempt ended ("here"), or the
#: posture the transition started from ("entry").
Restart = Literal["here", "entry"]
#: What the run does once a transition's last attempt missed its goals.
OnMiss = Literal["stop", "continue"]


@dataclass(frozen=True)
class GuardSpec:
    """Contact guards of a transition (:mod:`proprio.behaviours.guards`); None: off.

    ``start_free_load_max``: the search starts only once the free foot (the
    one that is not the floating base) carries at most this share of the
    weight; else the attempt misses ("free foot loaded").  The others reject
    a probe or a trial that changes the contact state, instead of letting
    the model average it in: ``free_load_max``, the free foot loaded again
    above this share (from at most it at the base point);
    ``min_plate_gap_mm``, the shoe plates closer than this (from at least it
    at the base point; where the measurement reports the gap);
    ``support_slip_max_mm``, the support foot moved farther than this (on
    the floor, in the world frame) from where the attempt started;
    ``free_slip_max_mm``, the free foot moved farther than this on the floor
    from where it stood at the base point (a shift or an unload, whose free
    foot stays where it stands).
    """

    start_free_load_max: float | None = None
    free_load_max: float | None = None
    min_plate_gap_mm: float | None = None
    support_slip_max_mm: float | None = None
    free_slip_max_mm: float | None = None

    @property
    def rejects_trials(self) -> bool:
        """True when some guard rejects probes and trials (the start guard does not)."""
        return any(
            g is not None
            for g in (
                self.free_load_max,
                self.min_plate_gap_mm,
                self.support_slip_max_mm,
                self.free_slip_max_mm,
            )
        )


@dataclass(frozen=True)
class RetrySpec:
    """One more attempt at a transition whose previous attempt missed its goals.

    It searches cold (fresh probes, no warm replay, the transition's cold
    ``convergence``) from where the missed attempt ended (``restart``
    "here"), or from the posture the transition started from ("entry"),
    with the transition's settings but for those given here: None keeps
    the transition's (``coupled``: the followers of this attempt's searched
    joints, in place of the transition's).  ``weights``: term name -> that
    term's weight (the same targets, weighed differently).  The goals, the targets, the warm
    settings and ``on_miss`` are the transition's: a retry cannot change
    them.
    """

    label: str
    convergence: ConvergenceSpec
    restart: Restart = "here"
    perturbation_rad: float | None = None
    max_step_rad: float | None = None
    probes: Literal["forward", "central"] | None = None
    joints: tuple[str, ...] | None = None
    coupled: tuple[tuple[str, str, float], ...] | None = None
    weights: Mapping[str, Any] = field(default_factory=dict)

    def apply(self, spec: TransitionSpec) -> TransitionSpec:
        """The spec this attempt searches with: ``spec`` (the transition's, as
        it stands in the run) with this retry's settings, cold."""
        terms = {
            name: replace(term, weight=self.weights[name]) if name in self.weights else term
            for name, term in spec.objective.terms.items()
        }
        optimizer = spec.optimizer
        if self.probes is not None:
            optimizer = optimizer.model_copy(update={"probes": self.probes})
        return replace(
            spec,
            joints=spec.joints if self.joints is None else self.joints,
            coupled=spec.coupled if self.coupled is None else self.coupled,
            objective=Objective(base_side=spec.objective.base_side, terms=terms),
            perturbation_rad=(
                spec.perturbation_rad if self.perturbation_rad is None else self.perturbation_rad
            ),
            max_step_rad=spec.max_step_rad if self.max_step_rad is None else self.max_step_rad,
            optimizer=optimizer,
            convergence=self.convergence,
            start_from=None,
            mirror=False,
            warm_start="trajectory",
        )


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
    #: the attempts after the first, in order, each tried once the one before
    #: missed its goals (:mod:`proprio.behaviours.attempts`)
    retries: tuple[RetrySpec, ...] = ()
    #: after the last attempt missed: stop the run (the robot holds) or go on
    on_miss: OnMiss = "stop"
    guards: GuardSpec = field(default_factory=GuardSpec)
    #: an attempt misses ("entry off") when the stance it starts from is farther
    #: than this from the previous transition's CoP or foot goals (mm); None: off
    max_entry_error_mm: float | None = None

    @property
    def attempts(self) -> int:
        """How many attempts the transition makes at most: the first and its retries."""
        return 1 + len(self.retries)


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


#: Defaults of a task's ``start_stance``: the shoe spacing within 15 mm of
#: its nominal, each shoe within 0.1 rad (5.7 deg) of flat, each foot carrying
#: at least 20 % of the load.
DEFAULT_SPACING_TOLERANCE_M = 0.015
DEFAULT_MAX_SHOE_TILT_RAD = 0.1
DEFAULT_MIN_LOAD_SHARE = 0.2


@dataclass(frozen=True)
class StanceSpec:
    """How the robot must stand before the first move (checked by
    :class:`~proprio.behaviours.stance.CheckStance`).

    - ``spacing_m``: the nominal lateral distance between the shoe centres
      (m; the nominal of the task's measured foot spacing), or None: not
      checked; ``spacing_tolerance_m``: how far the measured one may be off.
    - ``max_shoe_tilt_rad``: the largest tilt of a shoe from flat.
    - ``min_load_share``: the least share of the total load each foot carries.
    """

    spacing_m: float | None = None
    spacing_tolerance_m: float = DEFAULT_SPACING_TOLERANCE_M
    max_shoe_tilt_rad: float = DEFAULT_MAX_SHOE_TILT_RAD
    min_load_share: float = DEFAULT_MIN_LOAD_SHARE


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
    #: the stance checked before the first move (a task file always has one);
    #: None: not checked.
    start_stance: StanceSpec | None = None

    @property
    def transitions(self) -> tuple[TransitionSpec, ...]:
        return tuple(s.transition for s in self.steps if s.transition is not None)
