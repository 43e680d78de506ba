"""The task-file format: pydantic models of the YAML a roboticist writes.

A task file is *data*: a motion (a CoP shift, a walking cycle, a shoe
calibration) written as a sequence of posture transitions with targets in
the floating base (method.md, sections 2 and 3).  These models check the
*structure* of one file when it is loaded (unknown keys, wrong types,
malformed expressions, non-positive step bounds); :mod:`proprio.tasks.loader`
checks the *values* (joint names, parameters, the support polygon) when the
file is resolved into a :class:`proprio.tasks.plan.Plan`.

The field descriptions are the format's reference documentation: they are
what ``proprio schema`` prints as JSON Schema for editor completion.

Numbers that depend on the robot's stance are written as expressions over
named parameters, e.g. ``[s, W, 0]`` or ``[s/2, -w]`` (see
:mod:`proprio.tasks.expressions`); no other code can appear in a task file.
"""

from __future__ import annotations

import keyword
import math
import re
from typing import Annotated, Any, Literal

from proprio.tasks.expressions import ExpressionError, parse_expression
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
    field_validator,
    model_validator,
)

__all__ = [
    "BUILTIN_SETTINGS",
    "ITEM_KINDS",
    "MEASURABLE_QUANTITIES",
    "CalibrationItem",
    "ConvergenceSettings",
    "Coupling",
    "ExprValue",
    "FeetTargets",
    "HardwareChangeItem",
    "IncludeItem",
    "MeasuredParameter",
    "MirrorItem",
    "MirrorRuleSettings",
    "NoiseSettings",
    "OptimizerSettings",
    "RepeatItem",
    "SensingSettings",
    "SequenceItem",
    "Settings",
    "TaskFile",
    "TransitionItem",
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
    "warm_start": "trajectory",
    "weights": {
        "cop": [1.0e4, 1.0e4],
        "foot": [1.0e4, 1.0e4, 1.0e4, 1.0e3, 1.0e3, 1.0e3],
        "load": 100.0,
        "torso": [1.0e3, 1.0e3],
        "posture": 0.0,
    },
    "optimizer": {
        "kind": "gradient_descent",
        "step": 3.0e-4,
        "armijo_c": 1.0e-4,
        "armijo_shrink": 0.5,
        "armijo_max_trials": 4,
        "lm_damping": 0.01,
        "jacobian_refresh": 1,
        "tr_radius": 0.05,
        "tr_accept": 0.1,
        "tr_max_trials": 3,
        "tr_min_radius": 0.002,
        "tr_forced_steps": 1,
        "tr_probes": "forward",
        "tr_norm": "box",
        "spsa_stability": 2.0,
        "spsa_alpha": 0.602,
        "spsa_gamma": 0.101,
        "spsa_seed": 0,
    },
    "convergence": {
        "cost_threshold": 0.01,
        "min_improvement": 1.0e-4,
        "min_relative_improvement": 0.0,
        "max_updates": 30,
    },
}

_PARAM_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_STEP_NAME = re.compile(r"^[^@\s]+$")


class _Strict(BaseModel):
    """Unknown keys are errors: a typo must never be silently ignored."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class _NoNull(_Strict):
    """A nested setting: ``null`` is an error, not a silent "inherit".

    A setting left out inherits its default (deep-merged), and one written
    as ``null`` did the same without a word: ``cop_mm: null``, meant as "no
    CoP tolerance", kept the inherited 3 mm.
    """

    @field_validator("*", mode="before")
    @classmethod
    def _no_null(cls, value: object) -> object:
        if value is None:
            raise ValueError("null is not a value here: leave the key out to inherit its default")
        return value


# --------------------------------------------------------------------------- values


def _expr_value(value: object) -> float | str:
    """A finite number, or a string that parses as a whitelisted expression."""
    if isinstance(value, bool):
        raise ValueError(f"expected a number or an expression string, got {value!r}")
    if isinstance(value, int | float):
        if not math.isfinite(value):
            raise ValueError(f"numbers must be finite, got {value!r}")
        return float(value)
    if isinstance(value, str):
        try:
            return parse_expression(value).text
        except ExpressionError as exc:
            raise ValueError(str(exc)) from exc
    raise ValueError(f"expected a number or an expression string, got {value!r}")


#: A number or an arithmetic expression over parameters: ``0.03``, ``"s/2"``, ``"-w"``.
ExprValue = Annotated[
    float | str,
    PlainValidator(_expr_value),
    WithJsonSchema(
        {
            "anyOf": [
                {"type": "number"},
                {
                    "type": "string",
                    "description": "arithmetic over parameter names: numbers, names, "
                    "+ - * /, unary minus, parentheses (e.g. 's/2', '-w', '2*w')",
                },
            ]
        }
    ),
]


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError(f"must be finite, got {value!r}")
    return value


# Numbers are strict: "0.01" (a quoted string) is a type error, not silently a number.
Finite = Annotated[float, Strict(), AfterValidator(_finite)]
NonNegative = Annotated[float, Strict(), Field(ge=0.0), AfterValidator(_finite)]
Positive = Annotated[float, Strict(), Field(gt=0.0), AfterValidator(_finite)]
UnitOpen = Annotated[float, Strict(), Field(gt=0.0, lt=1.0)]
Fraction = Annotated[float, Strict(), Field(ge=0.0, lt=1.0)]
Count = Annotated[int, Strict(), Field(ge=1)]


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


ParamName = Annotated[str, AfterValidator(_param_name)]
StepName = Annotated[
    str,
    AfterValidator(_step_name),
    Field(description="unique name; '@' is reserved for repetitions (a_b@2)"),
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


class LoadTargets(_Strict):
    """Share of the total GRF a shoe should carry (fractions, 0..1)."""

    left: ExprValue | None = None
    right: ExprValue | None = None


class Weights(_NoNull):
    """Weights of Eq. 1 (the diagonal weighted norms)."""

    load: NonNegative | None = Field(
        default=None, description="weight of each load-share term (per unit share squared)"
    )
    torso: tuple[NonNegative, NonNegative] | None = Field(
        default=None, description="[w_roll, w_pitch] of the torso-tilt term, 1/rad^2"
    )
    posture: NonNegative | None = Field(
        default=None, description="weight of each joint of the posture term, 1/rad^2"
    )
    clearance: NonNegative | None = Field(
        default=None,
        description="weight of the shoe-clearance term, 1/m^2 (see min_shoe_gap)",
    )

    cop: tuple[NonNegative, NonNegative] | None = Field(
        default=None, description="[w_x, w_y] of the CoP term, 1/m^2"
    )
    foot: (
        tuple[NonNegative, NonNegative, NonNegative, NonNegative, NonNegative, NonNegative] | None
    ) = Field(
        default=None,
        description="[x, y, z, roll, pitch, yaw] weights of each foot term, "
        "1/m^2 for positions and 1/rad^2 for angles",
    )


class NoiseSettings(_NoNull):
    """Noise handling: repeated measurements and perturbation size from the measured noise.

    Left out (the default): no noise handling, one measurement per search and
    the fixed ``perturbation_rad``.  ``noise: {}`` switches it on with the
    defaults below.
    """

    enabled: bool | None = Field(
        default=None, description="false switches off noise handling the defaults switched on"
    )
    samples: Annotated[int, Strict(), Field(ge=2, le=20)] | None = Field(
        default=None,
        description="measurements of the start posture (no move between them) from which "
        "the residual noise is estimated; default 4",
    )
    k: Positive | None = Field(
        default=None,
        description="a finite difference must exceed k times its noise, else that joint's "
        "perturbation grows (at most max_step_rad); default 3",
    )
    max_repeats: Annotated[int, Strict(), Field(ge=1, le=20)] | None = Field(
        default=None,
        description="at most this many measurements averaged per search; default 4",
    )
    cost_fraction: UnitOpen | None = Field(
        default=None,
        description="repeat measurements until the noise adds at most this fraction of "
        "cost_threshold to the measured cost; default 0.1",
    )


class OptimizerSettings(_NoNull):
    """The update rule: how the searches of an update become a step."""

    kind: (
        Literal["gradient_descent", "armijo", "levenberg_marquardt", "trust_region", "spsa"] | None
    ) = Field(
        default=None,
        description="gradient_descent: fixed-step central differences (the paper, 2n+1 "
        "searches per update); armijo: the same with backtracking; levenberg_marquardt: "
        "damped Gauss-Newton on the measured residual vector (with jacobian_refresh > 1, "
        "Broyden updates between Jacobian refreshes: 1 search per update); trust_region: "
        "a linear model of the residual from the points measured so far, steps inside a "
        "trust radius and the joint limits; spsa: all joints perturbed at once (2 probe "
        "searches per update whatever the number of joints)",
    )
    step: Positive | None = Field(
        default=None,
        description="eta, rad^2 per cost unit (the initial step for Armijo, the gain a of SPSA)",
    )
    armijo_c: UnitOpen | None = Field(default=None, description="Armijo sufficient-decrease c")
    armijo_shrink: UnitOpen | None = Field(default=None, description="Armijo step factor")
    armijo_max_trials: Count | None = Field(
        default=None, description="Armijo: at most this many step sizes per update"
    )
    lm_damping: Positive | None = Field(
        default=None, description="Levenberg-Marquardt: initial damping lambda (relative)"
    )
    jacobian_refresh: Count | None = Field(
        default=None,
        description="Levenberg-Marquardt: measure the Jacobian by probes every N updates "
        "(and after an update that raised the cost); in between, Broyden rank-1 updates "
        "from the measured change of the residual.  1 (default): probe every update",
    )
    tr_radius: Positive | None = Field(
        default=None,
        description="trust_region: initial trust radius, rad: the length of a step "
        "(tr_norm ball) or its largest joint change (box); at most max_step_rad",
    )
    tr_accept: UnitOpen | None = Field(
        default=None,
        description="trust_region: accept a step when actual/predicted decrease >= this",
    )
    tr_max_trials: Count | None = Field(
        default=None, description="trust_region: at most this many trial steps per update"
    )
    tr_min_radius: Positive | None = Field(
        default=None,
        description="trust_region: a radius below this, rad, ends the trials of a model "
        "(new probes; the search stops when a fresh model gets there too)",
    )
    tr_forced_steps: Annotated[int, Strict(), Field(ge=0)] | None = Field(
        default=None,
        description="trust_region: when a freshly probed model finds no acceptable step, "
        "take its last trial anyway at most this many times in a row before stopping "
        "(0: stop at once); default 1",
    )
    tr_probes: Literal["forward", "central"] | None = Field(
        default=None,
        description="trust_region: how the model is probed: n forward differences "
        "(default) or 2n central ones (+ and -: less biased where friction makes the "
        "measurements depend on the way a posture was reached)",
    )
    tr_norm: Literal["ball", "box"] | None = Field(
        default=None,
        description="trust_region: box (default): the radius bounds each joint's change; "
        "ball: the Euclidean length of a step (the whole posture change)",
    )
    tr_contact_refresh: Fraction | None = Field(
        default=None,
        description="trust_region: probe afresh after an accepted step that took a foot's "
        "load share across this value (either way) since the model was probed: a foot "
        "that turned free (or was caught by friction) answers the joints differently, so "
        "the old model describes another contact state.  0: never; default 0.03",
    )
    tr_warm_refine_mm: Positive | None = Field(
        default=None,
        description="trust_region: a warm-started transition (a mirror, a repetition, "
        "start_from) that inherited its source's measured model and starts within this "
        "many mm of its CoP and foot goals only refines: it never probes afresh, and it "
        "ends where that model stops giving acceptable steps (one trial search per step). "
        "Farther off it is searched like a cold one until that model's own steps bring it "
        "within the distance (before any fresh probe): from there it only refines. Left "
        "out: a warm step may always probe afresh",
    )
    warm_replay_correct_mm: Positive | None = Field(
        default=None,
        description="trust_region or levenberg_marquardt: a warm start whose replay is "
        "predicted to land more than this many mm off its CoP or foot goals (predicted "
        "from where the robot stands and what the replay did to its source: a source "
        "solved from an unusual stance replays its own corrections) is corrected with "
        "the inherited model before it is driven. Left out: replays are driven as stored",
    )
    spsa_stability: NonNegative | None = Field(
        default=None, description="SPSA: A of the gain a_k = step / (k + 1 + A)^alpha"
    )
    spsa_alpha: Positive | None = Field(
        default=None, description="SPSA: decay exponent of the step gain (Spall: 0.602)"
    )
    spsa_gamma: NonNegative | None = Field(
        default=None,
        description="SPSA: decay exponent of the perturbation c_k = perturbation_rad / "
        "(k + 1)^gamma (Spall: 0.101)",
    )
    spsa_seed: Annotated[int, Strict(), Field(ge=0)] | None = Field(
        default=None, description="SPSA: seed of the random perturbation signs"
    )
    noise: NoiseSettings | None = Field(
        default=None,
        description="repeated measurements and perturbation size chosen against the "
        "measured noise (off when left out)",
    )


class ToleranceSettings(_NoNull):
    """The goals in their own units (any subset); the search stops once all hold."""

    cop_mm: Positive | None = Field(
        default=None, description="CoP error |C - C_d| at most this, mm"
    )
    foot_mm: Positive | None = Field(
        default=None, description="largest foot position error at most this, mm"
    )
    load: UnitOpen | None = Field(
        default=None, description="every targeted shoe's |share - target| at most this"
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


class Settings(_Strict):
    """Per-transition search settings; any field left out is inherited.

    Inheritance: built-in values < included files' ``defaults`` < this file's
    ``defaults`` < the transition's own fields (per field, nested ones too).
    """

    perturbation_rad: Positive | None = Field(
        default=None, description="finite-difference probe: each joint moves by +/- this, rad"
    )
    max_step_rad: Positive | None = Field(
        default=None, description="largest joint change per update, rad"
    )
    weights: Weights | None = None
    optimizer: OptimizerSettings | None = None
    convergence: ConvergenceSettings | None = None
    warm_convergence: ConvergenceSettings | None = Field(
        default=None,
        description="convergence settings that replace convergence's (field by field) in a "
        "warm-started transition (start_from, a mirror, a repetition), e.g. {tolerance: "
        "{cop_mm: 3, foot_mm: 3, load: 0.02}}: a replay that lands within the goals is done",
    )
    torso: tuple[ExprValue, ExprValue] | None = Field(
        default=None,
        description="torso [roll, pitch] target, rad, as the robot's inertial unit reports it "
        "(e.g. the standing tilt, {measure: torso_pitch}): keeps redundant joints from "
        "leaning the robot over; weighted by weights.torso; a mirror negates the roll",
    )
    posture: dict[str, ExprValue] | list[Annotated[str, Field(min_length=1)]] | None = Field(
        default=None,
        description="joint -> angle (rad) its measured reading should stay near, weighted by "
        "weights.posture: e.g. {LKneePitch: 0.7, RKneePitch: 0.7} keeps redundant leg joints "
        "from straightening the legs step by step; a list of joints, e.g. [RKneePitch], keeps "
        "each near its start posture angle; a mirror mirrors it",
    )
    min_shoe_gap: ExprValue | None = Field(
        default=None,
        description="metres the two shoe plates should keep between them, as vision measures "
        "them (sensing.clearance), weighted by weights.clearance: a foot pressed against the "
        "other shoe hangs on it and cannot slide; the term is zero while the gap is wider",
    )
    warm_start: Literal["trajectory", "final", "model"] | None = Field(
        default=None,
        description="how a warm-started transition (a mirror, a repetition, start_from) "
        "begins: trajectory (default): replay the stored solution's base points (mirrored "
        "for a mirror) relative to where the robot is, then refine; final: move straight "
        "to its final posture, then refine; model: no replay, refine from where the robot "
        "is with the stored model of the residual (trust region, Levenberg-Marquardt)",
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


def _foot_target(value: list[float | str]) -> list[float | str]:
    if len(value) not in (3, 6):
        raise ValueError(
            f"a foot target is [x, y, z] or [x, y, z, roll, pitch, yaw], got {len(value)} values"
        )
    return value


FootTarget = Annotated[
    list[ExprValue],
    AfterValidator(_foot_target),
    Field(
        description="[x, y, z] (m) or [x, y, z, roll, pitch, yaw] (m, rad) in the floating "
        "base; angles default to 0",
        json_schema_extra={"minItems": 3, "maxItems": 6},
    ),
]


class FeetTargets(_Strict):
    """Foot-pose targets; a side left out has no foot term in the cost."""

    left: FootTarget | None = None
    right: FootTarget | None = None


def _joints_kind(value: object) -> str:
    return "group" if isinstance(value, str) else "list"


JointsDef = Annotated[
    Annotated[str, Tag("group")]
    | Annotated[list[Annotated[str, Field(min_length=1)]], Field(min_length=1), Tag("list")],
    Discriminator(_joints_kind),
    Field(description="a joint group name, or a list of joint names"),
]


class TransitionItem(Settings):
    """One posture transition searched by the model-free method (Eq. 1).

    Targets are in the floating base of ``base``: that foot's frame with its
    roll and pitch removed (x forward, y left, z up, metres).
    """

    name: StepName
    base: Literal["left", "right"] = Field(
        description="support foot whose frame is the floating base"
    )
    joints: JointsDef
    cop: tuple[ExprValue, ExprValue] | None = Field(
        description="CoP target [x, y], m, or null for no CoP term (the key is required)"
    )
    feet: FeetTargets = Field(default_factory=FeetTargets)
    load: LoadTargets | None = Field(
        default=None,
        description="share of the GRF each shoe should carry (0..1), e.g. {left: 0.05} to "
        "unload the left foot before sliding it; weighted by weights.load",
    )
    advance_m: ExprValue = Field(
        default=0.0,
        description="planned forward advance of the robot (midpoint of the shoes) during "
        "this transition, m; summed into the plan's planned distance",
    )
    start_from: StepRef | None = Field(
        default=None,
        description="name of an earlier transition whose final posture is replayed "
        "first (a warm start)",
    )
    warm_from: Literal["named", "latest"] = Field(
        default="named",
        description="with start_from: named (default) replays exactly that transition; "
        "latest replays the most recent solved instance of its motion or of its mirror "
        "(mirrored when that is the other leg's), as a repeat's warm_from: latest does.  "
        "A closing step after a repeat then replays the last cycle's solution, not the "
        "first cycle's, which may have been solved from an unusual stance",
    )
    coupled: dict[str, Coupling] | None = Field(
        default=None,
        description="joints that are not searched but follow a searched one, e.g. "
        "{LAnkleRoll: {joint: LHipRoll, ratio: -1}}: with both feet down a closed chain "
        "moves without strain only along such directions (the lateral sway); a mirror "
        "mirrors them",
    )


class Coupling(_Strict):
    """A joint that follows a searched joint: it moves by ``ratio`` times the
    searched joint's change (see :mod:`proprio.behaviours.coupling`)."""

    joint: str = Field(description="the searched joint it follows (one of the transition's joints)")
    ratio: Finite = Field(description="its change per radian of that joint's change, e.g. -1")


class MirrorItem(Settings):
    """An earlier transition with left and right swapped (method.md, section 3).

    Base side swapped, joints renamed by the mirror rule, CoP y negated, foot
    targets swapped between sides with y, roll and yaw negated.  The search
    warm-starts from the mirrored final posture of ``of``.  Settings given
    here override the mirrored transition's own.
    """

    of: StepRef = Field(description="name of the earlier transition to mirror")
    name: StepName


class RepeatItem(_Strict):
    """Repeat a sub-sequence; iteration k > 1 names its transitions ``NAME@k``.

    Later iterations warm-start each transition from an earlier solution of
    the same motion: its first occurrence (``warm_from: first``) or the
    latest one of it or of its mirror (``latest``).
    Each iteration is one walking step (``step_index``).
    """

    times: Annotated[Count, Field(le=1000, description="number of iterations")]
    warm_from: Literal["first", "latest"] = Field(
        default="first",
        description="where iteration k > 1 warm-starts each transition NAME: first "
        "(default): from NAME's first occurrence; latest: from the most recent solved "
        "instance of NAME or of the transition it mirrors (or that mirrors it), mirrored "
        "when that is the other leg's.  A first occurrence solved from an unusual start "
        "(a foot left off its place) stores an unusual path; the latest solution reflects "
        "where the robot walks now",
    )
    sequence: Annotated[list[SequenceItem], Field(min_length=1)]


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
    """A shoe-calibration phase (MFSC, method.md section 5)."""

    kind: Literal["record_reference", "replay", "fit"] = Field(
        description="record_reference: store reference forces/CoP and the joint trajectory; "
        "replay: replay it and record raw voltages; fit: fit the cell calibration"
    )
    source: str = Field(default="", description="what to replay or fit (see the behaviour)")
    samples_per_posture: Count = 20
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

    max_loadcell_noise_n: Positive = Field(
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


class TaskFile(_Strict):
    """A proprio task file: a motion as a sequence of posture transitions."""

    name: StepName = Field(description="task name (shown in logs and summaries)")
    description: str = ""
    parameters: dict[ParamName, ParameterDef] = Field(
        default_factory=dict,
        description="name -> number, expression over earlier parameters, or "
        "{measure: QUANTITY, nominal: NUMBER}",
    )
    joint_groups: dict[StepName, Annotated[list[str], Field(min_length=1)]] = Field(
        default_factory=dict, description="name -> list of joint names"
    )
    start_posture: dict[str, Finite] | PostureName = Field(
        default_factory=dict,
        description="joint -> angle (rad) to move to before the task, or the name of one "
        "of the robot's postures (e.g. stand: the driver's named posture, whatever the robot)",
    )
    mirror: MirrorRuleSettings | None = None
    defaults: Settings | None = Field(
        default=None, description="settings of every transition unless it says otherwise"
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
    sequence: list[SequenceItem] = Field(default_factory=list, description="the steps, in order")

    @field_validator("start_posture", mode="before")
    @classmethod
    def _named_posture(cls, value: object) -> object:
        """A string names a robot posture: say what is wrong with it, not "not a mapping"."""
        return _posture_name(value) if isinstance(value, str) else value
