"""A resolved plan: what the tree builder consumes.

A task file (YAML, see :mod:`proprio.tasks.schema`) uses named parameters, includes,
repetition and mirrored transitions.  :func:`proprio.tasks.loader.resolve` turns it,
with the values measured at start, into a :class:`Plan`: a flat list of
:class:`TransitionSpec` with plain numbers only.  Nothing here knows YAML.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

from proprio.contracts import Side
from proprio.sensing.noise import LoadCellAveraging

if TYPE_CHECKING:
    from proprio.tasks.terms.cop import CopSpec
    from proprio.tasks.terms.feet import FeetSpec

__all__ = [
    "CalibrationSpec",
    "ConvergenceSpec",
    "HardwareChangeSpec",
    "MirrorRule",
    "NoiseSpec",
    "Objective",
    "OptimizerSpec",
    "Plan",
    "PlanStep",
    "GoalSpec",
    "ToleranceSpec",
    "TransitionSpec",
]

OptimizerKind = Literal["gradient_descent", "armijo", "levenberg_marquardt", "trust_region", "spsa"]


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
class NoiseSpec:
    """Noise handling of a transition's search (:mod:`proprio.behaviours.optimizers.noise`).

    At the start of the transition the base point is measured ``samples``
    times (no move in between) and the residual noise sigma (the norm of the
    per-component standard deviations) is estimated.  Then:

    - each search is the mean of ``repeats`` measurements, with ``repeats``
      the smallest count (at most ``max_repeats``) for which the noise adds
      at most ``cost_fraction`` of the cost threshold to f (1/2 sigma^2 / repeats);
    - after each finite-difference refresh, a joint whose measured signal
      |r(q + h e_j) - r(q - h e_j)| is below ``k`` times its noise gets a
      larger perturbation h_j next time (at most ``max_step_rad``).

    ``enabled: false`` switches it off where a task's defaults switched it on.
    """

    enabled: bool = True
    samples: int = 4
    k: float = 3.0
    max_repeats: int = 4
    cost_fraction: float = 0.1


@dataclass(frozen=True)
class OptimizerSpec:
    """Update rule. ``step`` is eta of q <- q - eta * grad f (rad^2 per cost unit).

    Armijo: start at ``step``, shrink by ``armijo_shrink`` until
    f(q - t g) <= f(q) - ``armijo_c`` * t * |g|^2, at most ``armijo_max_trials``.

    Levenberg-Marquardt: the same probes give a finite-difference Jacobian J
    of the weighted residual r (f = 1/2 r.r); the step solves
    (J^T J + lambda diag(J^T J)) d = -J^T r.  lambda starts at ``lm_damping``
    and adapts: x4 after an update that raised f, /3 after it lowered it.
    ``jacobian_refresh`` N > 1: J is measured by the probes every N updates
    only (and after an update that raised f); in between it is corrected by
    Broyden's rank-1 update from the step and the measured change of r, and
    the update costs one search (its base measurement).  ``step`` is unused.

    Trust region (``trust_region``): a linear model of r built from the
    points measured so far (first n forward-difference probes -- 2n, + and -,
    with ``tr_probes: central`` -- then every trial), the step minimises
    |r + J d| inside the trust region (``tr_norm: ball``: |d|_2 <= radius;
    ``box``: |d_j| <= radius), the step bound and the joint limits; a trial
    is accepted when actual/predicted decrease >= ``tr_accept``; the radius
    starts at ``tr_radius`` (at most ``max_step_rad``), doubles after a very
    good step at the boundary and halves after a poor or rejected one; at
    most ``tr_max_trials`` trials per update.  When no trial is accepted, or the radius falls below
    ``tr_min_radius``, the model is probed afresh; when a fresh model finds
    no acceptable step either, its last trial is taken anyway (at most
    ``tr_forced_steps`` times in a row: friction can make a target reachable
    only through a worse posture), and then the search stops.  An accepted
    step that took a foot's load share across ``tr_contact_refresh`` since
    the last probes (a foot turned free, or friction caught it) drops the
    old points and probes afresh: they describe another contact state.
    ``tr_warm_refine_mm`` (mm, or None): a warm-started transition that
    inherited its source's model and starts within that distance of its CoP
    and foot goals, or that the inherited model's accepted steps bring
    there before any fresh probe, never probes afresh from there (neither
    rule above applies to it); where that model gives no acceptable step it
    stops.
    ``warm_replay_correct_mm`` (mm, or None): a warm start whose plain replay
    is predicted (from where the robot stands and what the replay did to
    its source) to land farther than this from its CoP or foot goals is
    corrected with the inherited model before it is driven
    (:mod:`proprio.behaviours.replay`).

    SPSA (``spsa``): every joint perturbed at once by +/- c_k Delta (Delta
    random signs, ``spsa_seed``), g = (f+ - f-) / (2 c_k) Delta, step
    a_k g with a_k = ``step`` / (k + 1 + ``spsa_stability``)^``spsa_alpha``
    and c_k = perturbation / (k + 1)^``spsa_gamma``.

    ``noise``: None, or how repeated measurements and the perturbation size
    follow the measured noise (:class:`NoiseSpec`; a mapping is converted).
    """

    kind: OptimizerKind = "gradient_descent"
    step: float = 1.0
    armijo_c: float = 1e-4
    armijo_shrink: float = 0.5
    armijo_max_trials: int = 4
    lm_damping: float = 0.01
    jacobian_refresh: int = 1
    tr_radius: float = 0.05
    tr_accept: float = 0.1
    tr_max_trials: int = 3
    tr_min_radius: float = 0.002
    tr_forced_steps: int = 1
    tr_probes: Literal["forward", "central"] = "forward"
    tr_norm: Literal["ball", "box"] = "box"
    tr_contact_refresh: float = 0.03
    tr_warm_refine_mm: float | None = None
    warm_replay_correct_mm: float | None = None
    spsa_stability: float = 2.0
    spsa_alpha: float = 0.602
    spsa_gamma: float = 0.101
    spsa_seed: int = 0
    noise: NoiseSpec | None = None

    def __post_init__(self) -> None:
        noise: Any = self.noise
        if isinstance(noise, Mapping):
            object.__setattr__(self, "noise", NoiseSpec(**dict(noise)))

    @property
    def noise_handling(self) -> NoiseSpec | None:
        """``noise`` when it is set and enabled, else None."""
        return self.noise if self.noise is not None and self.noise.enabled else None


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
    optimizer: OptimizerSpec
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
