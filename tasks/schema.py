"""The task-file format: pydantic models of the YAML a roboticist writes.

A task file is *data*: a motion (a CoP shift, a walking cycle, a shoe
calibration) written as a sequence of posture transitions with targets in
the floating base (the seed paper, Sec. II-A and II-B: Fig. 1, Eq. 1,
Table I).  These models check the *structure* of one file when it is
loaded (unknown keys, wrong types, malformed expressions, non-positive step
bounds); :mod:`proprio.tasks.loader` checks the *values* (joint names,
parameters, the support polygon) when the file is resolved into a
:class:`proprio.tasks.plan.Plan`.

The field descriptions are the format's reference documentation: they are
what ``proprio schema`` prints as JSON Schema for editor completion.

Numbers that depend on the robot's stance are written as expressions over
named parameters, e.g. ``[s, W, 0]`` or ``[s/2, -w]`` (see
:mod:`proprio.tasks.expressions`); no other code can appear in a task file.
"""

from __future__ import annotations

import keyword
import re
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    PlainValidator,
    Strict,
    Tag,
    WithJsonSchema,
    create_model,
    field_validator,
    model_validator,
)

from proprio.tasks.limits import (
    MAX_GOAL_MM,
    MAX_JOINT_ANGLE_RAD,
    MAX_LOADCELL_NOISE_N,
    MAX_PERTURBATION_RAD,
    MAX_STEP_RAD,
)
from proprio.tasks.optimizers import OptimizerSettings
from proprio.tasks.terms import TERMS
from proprio.tasks.terms.feet import FeetTargets
from proprio.tasks.terms.load import LoadTargets
from proprio.tasks.values import (
    Count,
    ExprValue,
    Finite,
    Fraction,
    NonNegative,
    Positive,
    UnitOpen,
)
from proprio.tasks.values import NoNullModel as _NoNull
from proprio.tasks.values import StrictModel as _Strict

__all__ = [
    "BUILTIN_SETTINGS",
    "ITEM_KINDS",
    "MEASURABLE_QUANTITIES",
    "CalibrationItem",
    "ConvergenceSettings",
    "Coupling",
    "ExprValue",
    "FeetTargets",
    "GoalSettings",
    "GuardSettings",
    "HardwareChangeItem",
    "IncludeItem",
    "LoadTargets",
    "MeasuredParameter",
    "MirrorItem",
    "MirrorRuleSettings",
    "OptimizerSettings",
    "Profile",
    "RepeatItem",
    "RepeatWarm",
    "RETRY_REFUSED_KEYS",
    "RetrySettings",
    "SensingSettings",
    "SequenceItem",
    "Settings",
    "StartStanceSettings",
    "TaskFile",
    "TransitionItem",
    "TransitionWarm",
    "WarmSettings",
    "Weights",
]

#: Quantities the runner measures on the robot at start: the shoe spacing
#: (metres, from the camera) and the torso's tilt (radians, from the inertial unit).
MEASURABLE_QUANTITIES: tuple[str, ...] = (
    "foot_spacing",
    "half_foot_spacing",
    "torso_roll",
    "torso_pitch",
)
MeasurableQuantity = Literal["foot_spacing", "half_foot_spacing", "torso_roll", "torso_pitch"]

#: Keys of a sequence item; each item has exactly one of them.
ITEM_KINDS: tuple[str, ...] = (
    "transition",
    "mirror",
    "repeat",
    "include",
    "calibration",
    "hardware_change",
)

#: Per-transition settings used where neither the task's ``defaults`` nor the
#: transition itself says otherwise.  Scale: a 1 cm CoP or foot error, or a
#: 1.8 deg foot angle error, costs about 0.5 (Eq. 1), so ``cost_threshold``
#: 0.01 means "within about 1.4 mm".  Shipped tasks state their own values.
BUILTIN_SETTINGS: dict[str, Any] = {
    "perturbation_rad": 0.01,
    "max_step_rad": 0.05,
    "warm": {"replay": "trajectory"},
    "weights": {t.weight_key: t.builtin_weight for t in TERMS if t.builtin_weight is not None},
    "optimizer": {"kind": "gradient_descent"},
    "goals": {"cop_mm": 5.0, "foot_mm": 5.0, "load": 0.05},
    "retries": [],
    "on_miss": "stop",
    "guards": {},
    "convergence": {
        "cost_threshold": 0.01,
        "min_improvement": 1.0e-4,
        "min_relative_improvement": 0.0,
        "max_updates": 30,
    },
}

_PARAM_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_STEP_NAME = re.compile(r"^[^@\s]+$")


def _posture_name(name: str) -> str:
    if not _PARAM_NAME.match(name):
        raise ValueError(f"a posture name is an identifier (e.g. stand), got {name!r}")
    return name


#: The name of one of the robot's postures (``stand``), as its driver offers them.
PostureName = Annotated[str, Strict(), AfterValidator(_posture_name)]


def _param_name(name: str) -> str:
    if not _PARAM_NAME.match(name) or keyword.iskeyword(name):
        raise ValueError(
            f"parameter names are identifiers (letters, digits, '_'; not a Python "
            f"keyword), got {name!r}"
        )
    return name


def _step_name(name: str) -> str:
    if not _STEP_NAME.match(name):
        raise ValueError(
            f"names may not be empty or contain whitespace or '@' (reserved for "
            f"repetitions), got {name!r}"
        )
    return name


def _step_ref(name: str) -> str:
    if not name or any(c.isspace() for c in name):
        raise ValueError(f"a transition name may not be empty or contain whitespace, got {name!r}")
    return name


#: A goal or tolerance of a position, mm (at most the farthest a target may be).
GoalMm = Annotated[Positive, Field(le=MAX_GOAL_MM)]
#: A joint angle a task names, rad.
JointAngle = Annotated[Finite, Field(ge=-MAX_JOINT_ANGLE_RAD, le=MAX_JOINT_ANGLE_RAD)]

ParamName = Annotated[str, AfterValidator(_param_name)]
StepName = Annotated[
    str,
    AfterValidator(_step_name),
    Field(description="unique name; '@' is reserved for repetitions (a_b@2)"),
]
#: A profile's name (a key of ``profiles:``).
ProfileName = Annotated[
    str, AfterValidator(_step_name), Field(description="name of a profile (no whitespace)")
]
#: A reference to a profile by name.
ProfileRef = Annotated[
    str, AfterValidator(_step_ref), Field(description="name of a profile (profiles:)")
]
#: A reference to a transition by name; may name a repetition (``a_b@2``).
StepRef = Annotated[
    str, AfterValidator(_step_ref), Field(description="name of an earlier transition")
]


def _option_value(value: object) -> str:
    """Driver options are strings, as on the command line; scalars are converted."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float | str):
        return str(value)
    raise ValueError(f"a driver option value is a string or a number, got {value!r}")


DriverOptionValue = Annotated[
    str,
    PlainValidator(_option_value),
    WithJsonSchema({"type": ["string", "number", "boolean"]}),
]

# ----------------------------------------------------------------------- parameters


class MeasuredParameter(_Strict):
    """A parameter measured on the robot when the task starts (or a transition does).

    ``at`` defers the measurement to the moment a named transition starts:
    in a composed task (walk, then calibrate) the stance the calibration
    starts from is where the walk ended, not where the run began.
    """

    measure: MeasurableQuantity = Field(
        description="quantity the runner measures at start: 'foot_spacing' (lateral "
        "distance between the shoe centres, m), 'half_foot_spacing' (w, half of it), "
        "'torso_roll' or 'torso_pitch' (the inertial unit's standing tilt, rad)"
    )
    nominal: Finite = Field(
        description="value used when nothing is measured (e.g. `proprio validate`), "
        "in the quantity's unit (m or rad)"
    )
    at: StepRef | None = Field(
        default=None,
        description="measure it when this transition starts instead of when the task "
        "starts (no transition before it may use the parameter)",
    )


def _parameter_kind(value: object) -> str:
    return "measured" if isinstance(value, dict) else "value"


ParameterDef = Annotated[
    Annotated[MeasuredParameter, Tag("measured")] | Annotated[ExprValue, Tag("value")],
    Discriminator(_parameter_kind),
]

# ------------------------------------------------------------------------- settings


#: Weights of Eq. 1: one key per cost term (:mod:`proprio.tasks.terms`), in residual order.
Weights = create_model(
    "Weights",
    __base__=_NoNull,
    __doc__="Weights of Eq. 1 (the diagonal weighted norms), one key per cost term.",
    __module__=__name__,
    **{t.weight_key: t.weight_field() for t in TERMS},  # type: ignore[arg-type]
)


class ToleranceSettings(_NoNull):
    """The goals in their own units (any subset); the search stops once all hold."""

    cop_mm: GoalMm | None = Field(default=None, description="CoP error |C - C_d| at most this, mm")
    foot_mm: GoalMm | None = Field(
        default=None, description="largest foot position error at most this, mm"
    )
    load: UnitOpen | None = Field(
        default=None, description="every targeted shoe's |share - target| at most this"
    )


class GoalSettings(_NoNull):
    """What a transition must reach to succeed, in the goals' own units.

    Judged on the last base point, apart from the stopping rules: a search
    that stopped off its goals is reported as missed.
    """

    cop_mm: GoalMm | None = Field(
        default=None, description="CoP error |C - C_d| at most this, mm; default 5"
    )
    foot_mm: GoalMm | None = Field(
        default=None, description="largest foot position error at most this, mm; default 5"
    )
    load: UnitOpen | None = Field(
        default=None,
        description="every targeted shoe's |share - target| at most this; default 0.05",
    )


class ConvergenceSettings(_NoNull):
    """When a transition's search stops (whichever comes first)."""

    tolerance: ToleranceSettings | None = Field(
        default=None,
        description="stop as soon as the last base point meets every tolerance given: the "
        "goals in mm and load share, where the cost also carries the torso and posture "
        "terms (a warm-started step that lands within them needs no search at all)",
    )

    cost_threshold: NonNegative | None = Field(
        default=None, description="stop when the cost f is below this"
    )
    min_improvement: NonNegative | None = Field(
        default=None, description="stop when two consecutive costs differ by less than this"
    )
    min_relative_improvement: Fraction | None = Field(
        default=None,
        description="stop when two consecutive costs differ by less than this fraction of "
        "the cost (the relative form of min_improvement, as scipy's ftol: a search stuck "
        "far from its goal, whose cost the noise moves by more than min_improvement); "
        "default 0 (off)",
    )
    max_updates: Count | None = Field(
        default=None, description="stop after this many gradient updates"
    )


#: How a warm-started transition gets to where it refines.
WarmReplay = Literal["trajectory", "final", "model"]


class WarmSettings(_NoNull):
    """How a warm-started transition begins (a mirror, a repetition, ``warm.from``)."""

    replay: WarmReplay | None = Field(
        default=None,
        description="trajectory (default): replay the stored solution's base points (mirrored "
        "for a mirror) relative to where the robot is, then refine; final: move straight to "
        "its final posture, then refine; model: no replay, refine from where the robot is "
        "with the stored model of the residual (trust region, Levenberg-Marquardt)",
    )


class TransitionWarm(WarmSettings):
    """A transition's warm start: the stored solution it begins from, and how.

    ``{from: onto_left, pick: latest, replay: trajectory}``: replay the latest
    solution of onto_left's motion (or of its mirror), then refine.
    """

    from_: StepRef | None = Field(
        default=None,
        alias="from",
        description="name of an earlier transition whose stored solution this one starts "
        "from (a warm start); left out: it starts where the robot stands",
    )
    pick: Literal["named", "latest"] | None = Field(
        default=None,
        description="which solution of `from` (needs `from`): named (default): exactly that "
        "transition's; latest: the most recent solved instance of its motion or of its "
        "mirror (mirrored when that is the other leg's), e.g. a closing step after a repeat "
        "replays the last cycle, not the first one",
    )


class RepeatWarm(_NoNull):
    """Where iteration k > 1 of a repeat warm-starts each transition NAME."""

    pick: Literal["first", "latest"] | None = Field(
        default=None,
        description="first (default): from NAME's first occurrence; latest: from the most "
        "recent solved instance of NAME or of the transition it mirrors (or that mirrors "
        "it), mirrored when that is the other leg's: the latest solution reflects where the "
        "robot walks now, a first one solved from an unusual stance does not",
    )


def _joints_kind(value: object) -> str:
    return "group" if isinstance(value, str) else "list"


JointsDef = Annotated[
    Annotated[str, Tag("group")]
    | Annotated[list[Annotated[str, Field(min_length=1)]], Field(min_length=1), Tag("list")],
    Discriminator(_joints_kind),
    Field(description="a joint group name, or a list of joint names"),
]


def _load_share(value: float) -> float:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"a load share is a fraction of the weight, in [0, 1]; got {value!r}")
    return value


#: A foot's share of the measured weight, in [0, 1].
LoadShare = Annotated[float, Strict(), AfterValidator(_load_share)]


def _attempt_count(value: int) -> int:
    if value < 1:
        raise ValueError(f"a transition makes at least one attempt (its first search), got {value}")
    return value


class GuardSettings(_NoNull):
    """Contact guards: a search that would change the contact is stopped or
    its step rejected instead of averaged into the model (any subset)."""

    start_free_load_max: LoadShare | None = Field(
        default=None,
        description="the search starts only once the free foot (the one that is not the "
        "`base`) carries at most this share of the weight, measured where the attempt "
        "starts (after a warm replay); else the attempt misses ('free foot loaded'): for a "
        "slide or a lift",
    )
    free_load_max: LoadShare | None = Field(
        default=None,
        description="a probe or a trial that loads the free foot above this share again (it "
        "carried at most this at the base point) is rejected: left out of the model, the "
        "trust region shrunk (optimizer kind trust_region)",
    )
    min_plate_gap_mm: Positive | None = Field(
        default=None,
        description="a probe or a trial that brings the shoe plates closer than this (mm; they "
        "were at least this far apart at the base point) is rejected, where the measurement "
        "reports the gap (optimizer kind trust_region)",
    )
    support_slip_max_mm: Positive | None = Field(
        default=None,
        description="a probe or a trial at which the support foot has moved farther than this "
        "(mm, on the floor) from where the attempt started is rejected (optimizer kind "
        "trust_region)",
    )
    free_slip_max_mm: Positive | None = Field(
        default=None,
        description="a probe or a trial at which the free foot has moved farther than this "
        "(mm, on the floor) from where it stood at the base point is rejected: for a shift "
        "or an unload, whose free foot stays where it stands (optimizer kind trust_region)",
    )


#: Keys a retry may not have: it searches for the same goals and targets.
RETRY_REFUSED_KEYS: tuple[str, ...] = (
    "goals",
    "warm",
    "warm_convergence",
    "on_miss",
    "retries",
    "attempts",
    "guards",
    "max_entry_error_mm",
    "convergence",
    "optimizer",
    *(k for t in TERMS for k in (*t.item_fields(), *t.setting_fields())),
)


class Coupling(_Strict):
    """A joint that follows a searched joint: it moves by ``ratio`` times the
    searched joint's change (see :mod:`proprio.behaviours.coupling`)."""

    joint: str = Field(description="the searched joint it follows (one of the transition's joints)")
    ratio: Finite = Field(description="its change per radian of that joint's change, e.g. -1")


class RetrySettings(_NoNull):
    """One more attempt, made when the one before missed its goals.

    Each retry searches cold (fresh probes, no warm replay) for the same
    goals and targets; the keys below change how it searches, for that
    attempt only.
    """

    label: Annotated[str, Field(min_length=1)] = Field(
        description="what the attempt tries, shown in the progress and the summary "
        "(e.g. 'in smaller probes')"
    )
    restart: Literal["here", "entry"] | None = Field(
        default=None,
        description="here (default): search on from where the missed attempt ended; entry: "
        "first move back, step-bounded, to the posture the transition started from",
    )
    perturbation_rad: Positive | None = Field(
        default=None, description="finite-difference probe of this attempt, rad"
    )
    max_step_rad: Positive | None = Field(
        default=None, description="largest joint change per update of this attempt, rad"
    )
    max_updates: Count | None = Field(
        default=None, description="stop this attempt after this many updates"
    )
    probes: Literal["forward", "central"] | None = Field(
        default=None, description="the trust region's probes in this attempt"
    )
    joints: JointsDef | None = None  # type: ignore[valid-type]
    coupled: dict[str, Coupling] | None = Field(
        default=None,
        description="the joints that follow this attempt's searched joints, in place of the "
        "transition's coupled (written for the transition's leg; a mirror mirrors them), e.g. "
        "the ankle rolls apart from the hip rolls: {RHipRoll: {joint: LHipRoll, ratio: 1}, "
        "RAnkleRoll: {joint: LAnkleRoll, ratio: 1}}",
    )
    weights: Weights | None = Field(  # type: ignore[valid-type]
        default=None,
        description="term weights of this attempt (over the transition's, field by field): "
        "the same targets, weighed differently, e.g. {cop: [1.0e5, 1.0e5]}",
    )


class _SettingsFields(_Strict):
    perturbation_rad: Annotated[Positive, Field(le=MAX_PERTURBATION_RAD)] | None = Field(
        default=None,
        description="finite-difference probe: each joint moves by +/- this, rad "
        f"(at most {MAX_PERTURBATION_RAD})",
    )
    max_step_rad: Annotated[Positive, Field(le=MAX_STEP_RAD)] | None = Field(
        default=None,
        description=f"largest joint change per update, rad (at most {MAX_STEP_RAD})",
    )
    weights: Weights | None = None  # type: ignore[valid-type]
    optimizer: OptimizerSettings | None = Field(
        default=None,
        description="the update rule, one of the kinds told apart by `kind` (gradient_descent: "
        "the paper's fixed step; armijo: with backtracking; levenberg_marquardt: damped "
        "Gauss-Newton on the residual vector; trust_region: a linear model of the residual "
        "from the points measured so far; spsa: all joints perturbed at once).  A block "
        "overrides the inherited settings of the same kind field by field; a block of "
        "another kind inherits only `noise` and starts the rest from that kind's defaults",
    )
    convergence: ConvergenceSettings | None = None
    goals: GoalSettings | None = Field(
        default=None,
        description="what the transition must reach to count as met (judged on its last "
        "base point, whatever stopped the search): {cop_mm: 5, foot_mm: 5, load: 0.05} "
        "unless the task says otherwise",
    )
    warm_convergence: ConvergenceSettings | None = Field(
        default=None,
        description="convergence settings that replace convergence's (field by field) in a "
        "warm-started transition (warm.from, a mirror, a repetition), e.g. {tolerance: "
        "{cop_mm: 3, foot_mm: 3, load: 0.02}}: a replay that lands within the goals is done",
    )
    warm: WarmSettings | None = Field(
        default=None,
        description="how a warm-started transition (a mirror, a repetition, warm.from) "
        "begins: {replay: trajectory | final | model}",
    )
    retries: list[RetrySettings] | None = Field(
        default=None,
        description="the attempts after the first, in order: each is made once the attempt "
        "before missed its goals (or a guard stopped it), e.g. [{label: search on from here, "
        "restart: here}, {label: in smaller probes, perturbation_rad: 0.005}]; a list "
        "replaces the inherited one; [] makes one attempt",
    )
    attempts: Annotated[int, Strict(), AfterValidator(_attempt_count)] | None = Field(
        default=None,
        description="at most this many attempts (the first search, then the first "
        "attempts - 1 retries); left out: 1 + the number of retries",
    )
    on_miss: Literal["stop", "continue"] | None = Field(
        default=None,
        description="after the last attempt missed: stop (default) ends the run there, the "
        "robot holding (--resume searches the transition again); continue goes on to the "
        "next transition",
    )
    guards: GuardSettings | None = Field(
        default=None,
        description="contact guards: {start_free_load_max, free_load_max, min_plate_gap_mm, "
        "support_slip_max_mm, free_slip_max_mm}",
    )
    max_entry_error_mm: Positive | None = Field(
        default=None,
        description="an attempt misses ('entry off') when the stance the transition starts "
        "from is farther than this (mm) from the previous transition's CoP or foot goals",
    )


#: Per-transition search settings, with each cost term's own keys (torso, posture, ...).
Settings = create_model(
    "Settings",
    __base__=_SettingsFields,
    __doc__="""Per-transition search settings; any field left out is inherited.

    Inheritance: built-in values < included files' ``defaults`` < this file's
    ``defaults`` < the named profile and the profiles it extends (the base
    first) < the transition's own fields (per field, nested ones too).
    """,
    __module__=__name__,
    **{k: f for t in TERMS for k, f in t.setting_fields().items()},  # type: ignore[arg-type]
)


class Profile(Settings):  # type: ignore[valid-type, misc]
    """Named settings (``profiles:``) a transition or a mirror takes with ``profile:``.

    A profile holds the tuning (weights, optimizer, convergence, goals, the
    steering terms), so that a transition shows its goals.
    """

    extends: ProfileRef | None = Field(
        default=None,
        description="a profile whose settings this one builds on (this one's win, field by "
        "field); profiles may extend each other in a chain, not in a cycle",
    )


class MirrorRuleSettings(_Strict):
    """How to mirror joint names and postures left <-> right."""

    left_prefix: str | None = Field(default=None, min_length=1, description="default 'L'")
    right_prefix: str | None = Field(default=None, min_length=1, description="default 'R'")
    negate: list[str] | None = Field(
        default=None,
        description="joint-name suffixes whose angle changes sign when mirrored "
        "(roll and yaw joints, e.g. HipRoll)",
    )


# ---------------------------------------------------------------------------- items


class _TransitionFields(Settings):  # type: ignore[valid-type, misc]
    name: StepName
    base: Literal["left", "right"] = Field(
        description="support foot whose frame is the floating base"
    )
    joints: JointsDef
    profile: ProfileRef | None = Field(
        default=None, description="the profile (profiles:) whose settings this transition takes"
    )
    advance_m: ExprValue = Field(
        default=0.0,
        description="planned forward advance of the robot (midpoint of the shoes) during "
        "this transition, m; summed into the plan's planned distance",
    )
    warm: TransitionWarm | None = Field(  # type: ignore[assignment]
        default=None,
        description="start from an earlier transition's stored solution (a warm start): "
        "{from: NAME, pick: named | latest, replay: trajectory | final | model}",
    )
    coupled: dict[str, Coupling] | None = Field(
        default=None,
        description="joints that are not searched but follow a searched one, e.g. "
        "{LAnkleRoll: {joint: LHipRoll, ratio: -1}}: with both feet down a closed chain "
        "moves without strain only along such directions (the lateral sway); a mirror "
        "mirrors them",
    )


#: A transition: its own keys and each cost term's goal keys (cop, feet, load).
TransitionItem = create_model(
    "TransitionItem",
    __base__=_TransitionFields,
    __doc__="""One posture transition searched by the model-free method (Eq. 1).

    Targets are in the floating base of ``base``: that foot's frame with its
    roll and pitch removed (x forward, y left, z up, metres).
    """,
    __module__=__name__,
    **{k: f for t in TERMS for k, f in t.item_fields().items()},  # type: ignore[arg-type]
)


class MirrorItem(Settings):  # type: ignore[valid-type, misc]
    """An earlier transition with left and right swapped (the seed paper, Sec. II-A).

    Base side swapped, joints renamed by the mirror rule, every cost term
    mirrored by its own rule (CoP y negated, foot targets swapped between
    sides with y, roll and yaw negated, ...).  The search warm-starts from
    the mirrored final posture of ``of``.  Settings given here (or by its
    profile) override the mirrored transition's own.
    """

    of: StepRef = Field(description="name of the earlier transition to mirror")
    name: StepName
    profile: ProfileRef | None = Field(
        default=None,
        description="a profile (profiles:) whose settings override the mirrored transition's",
    )


class RepeatItem(_Strict):
    """Repeat a sub-sequence; iteration k > 1 names its transitions ``NAME@k``.

    Later iterations warm-start each transition from an earlier solution of
    the same motion: its first occurrence (``warm: {pick: first}``) or the
    latest one of it or of its mirror (``pick: latest``).
    Each iteration is one walking step (``step_index``).
    """

    times: Annotated[Count, Field(le=1000, description="number of iterations")]
    warm: RepeatWarm | None = Field(
        default=None,
        description="where iteration k > 1 warm-starts each transition: {pick: first | latest}",
    )
    sequence: Annotated[
        list[SequenceItem], Field(min_length=1, description="the steps repeated, in order")
    ]


class IncludeItem(_Strict):
    """Insert another task file's sequence here.

    Its parameters, joint groups, defaults, start posture, mirror rule and
    driver options merge *under* this file's (this file wins).
    """

    task: str = Field(
        min_length=1,
        description="path relative to this file, or the name of a shipped task",
    )


class CalibrationItem(_Strict):
    """A shoe-calibration phase (MFSC, the seed paper's Sec. IV)."""

    kind: Literal["record_reference", "replay", "fit"] = Field(
        description="record_reference: store reference forces/CoP and the joint trajectory; "
        "replay: replay it and record raw voltages; fit: fit the cell calibration"
    )
    source: str = Field(default="", description="what to replay or fit (see the behaviour)")
    samples_per_posture: Count = Field(
        default=20, description="load-cell readings averaged at each recorded posture"
    )
    test_fraction: Fraction = Field(
        default=0.3, description="fraction of samples held out for the test MAE"
    )
    weights: tuple[NonNegative, NonNegative, NonNegative] = Field(
        default=(1.0, 1.0, 1.0), description="[w_n, w_c, w_f] of Eq. 12"
    )


class HardwareChangeItem(_Strict):
    """A pause for the operator to change the hardware (e.g. mount a payload)."""

    description: str = Field(min_length=1, description="what the operator must do")


class SequenceItem(_Strict):
    """One entry of a sequence: exactly one of the keys below."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, json_schema_extra={"minProperties": 1, "maxProperties": 1}
    )

    transition: TransitionItem | None = None
    mirror: MirrorItem | None = None
    repeat: RepeatItem | None = None
    include: IncludeItem | None = None
    calibration: CalibrationItem | None = None
    hardware_change: HardwareChangeItem | None = None

    @model_validator(mode="before")
    @classmethod
    def _at_most_one_kind(cls, data: Any) -> Any:
        if not isinstance(data, dict | BaseModel):
            raise ValueError(f"a sequence item is a mapping with one key: {', '.join(ITEM_KINDS)}")
        if isinstance(data, dict):
            kinds = [k for k in ITEM_KINDS if k in data]
            if len(kinds) > 1:
                raise ValueError(f"a sequence item has exactly one key, got {', '.join(kinds)}")
        return data

    @model_validator(mode="after")
    def _exactly_one_kind(self) -> SequenceItem:
        if self.kind is None:
            raise ValueError(f"a sequence item needs one of: {', '.join(ITEM_KINDS)}")
        return self

    @property
    def kind(self) -> str | None:
        """Which key this item has."""
        for k in ITEM_KINDS:
            if getattr(self, k) is not None:
                return k
        return None


RepeatItem.model_rebuild()

# ------------------------------------------------------------------------- the file


class SensingSettings(_NoNull):
    """How the sensor reads the robot (:mod:`proprio.sensing.noise`).

    Left out: every measurement averages the sensor's 10 load-cell readings.
    """

    max_loadcell_noise_n: Annotated[Positive, Field(le=MAX_LOADCELL_NOISE_N)] = Field(
        description="the load cells' per-reading noise (N, one cell's standard deviation) "
        "this task was tuned at or below: while the readings spread more (the running "
        "median of their spread), a measurement averages more of them, so that its mean "
        "is as precise as 10 readings at this noise"
    )
    max_loadcell_readings: Annotated[int, Strict(), Field(ge=10, le=1000)] = Field(
        default=90,
        description="the most load-cell readings one measurement averages (the robot "
        "stands still for them: 10 ms each on the simulator)",
    )


class StartStanceSettings(_NoNull):
    """How the robot must stand before the first move; a run that finds it
    otherwise stops before anything moves.  Left out: these defaults."""

    spacing_tolerance_mm: Annotated[float, Strict(), Field(gt=0.0, le=100.0)] = Field(
        default=15.0,
        description="how far (mm) the lateral distance between the shoe centres may be from "
        "the nominal of the task's measured foot spacing (not checked without one)",
    )
    max_shoe_tilt_rad: Annotated[float, Strict(), Field(gt=0.0, le=0.5)] = Field(
        default=0.1, description="the largest tilt of a shoe from flat (rad)"
    )
    min_load_share: Annotated[float, Strict(), Field(ge=0.0, lt=0.5)] = Field(
        default=0.2, description="the least share of the total load each foot must carry"
    )


class TaskFile(_Strict):
    """A proprio task file: a motion as a sequence of posture transitions."""

    name: StepName = Field(description="task name (shown in logs and summaries)")
    description: str = Field(
        default="", description="what the task does, in a sentence or two (kept in the plan)"
    )
    parameters: dict[ParamName, ParameterDef] = Field(
        default_factory=dict,
        description="name -> number, expression over earlier parameters, or "
        "{measure: QUANTITY, nominal: NUMBER}",
    )
    joint_groups: dict[StepName, Annotated[list[str], Field(min_length=1)]] = Field(
        default_factory=dict, description="name -> list of joint names"
    )
    start_posture: dict[str, JointAngle] | PostureName = Field(
        default_factory=dict,
        description="joint -> angle (rad) to move to before the task, or the name of one "
        "of the robot's postures (e.g. stand: the driver's named posture, whatever the robot)",
    )
    mirror: MirrorRuleSettings | None = None
    defaults: Settings | None = Field(  # type: ignore[valid-type]
        default=None, description="settings of every transition unless it says otherwise"
    )
    profiles: dict[ProfileName, Profile] = Field(
        default_factory=dict,
        description="name -> settings a transition or a mirror takes with profile: NAME "
        "(over the defaults, under its own fields); a profile may extend another",
    )
    driver_options: dict[str, dict[str, DriverOptionValue]] = Field(
        default_factory=dict,
        description="driver name -> {KEY: VALUE} defaults, merged under --driver-opt",
    )
    sensing: SensingSettings | None = Field(
        default=None,
        description="how the sensor reads the robot: more load-cell readings where they "
        "are noisier than the task was tuned at (off when left out)",
    )
    start_stance: StartStanceSettings | None = Field(
        default=None,
        description="how the robot must stand before the first move: foot spacing, shoe "
        "flatness, both feet loaded (defaults when left out)",
    )
    sequence: list[SequenceItem] = Field(default_factory=list, description="the steps, in order")

    @field_validator("start_posture", mode="before")
    @classmethod
    def _named_posture(cls, value: object) -> object:
        """A string names a robot posture: say what is wrong with it, not "not a mapping"."""
        return _posture_name(value) if isinstance(value, str) else value
