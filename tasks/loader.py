"""Task files in, :class:`proprio.tasks.plan.Plan` out: load, compose, resolve, and every error.

Two stages, both before the robot moves:

1. :func:`load_task` reads a YAML file (with line numbers), validates its
   *structure* against :mod:`proprio.tasks.schema`, and loads its ``include`` items
   recursively (detecting include cycles).  The result, a
   :class:`LoadedTask`, still contains expressions and names.
2. :func:`resolve` combines the loaded task with what is only known at run
   time -- the values measured on the robot, its joint names and limits, the
   rig's shoe outlines -- and produces a flat, numeric :class:`Plan`.  This
   is where joint names, parameters, references between transitions and the
   support polygon are checked.

Composition rules (documented in the schema too):

- ``include`` inserts the included file's sequence in place; its parameters,
  joint groups, defaults, start posture, mirror rule and driver options merge
  *under* the includer's (the includer wins; of two includes the later wins).
  All expressions are evaluated in the merged namespace, so an includer can
  override e.g. the step length ``s`` of an included walk.
- A parameter expression may only use parameters defined before it in the
  same file, or in files that file includes.
- ``profiles`` are named settings; a transition or a mirror takes one with
  ``profile: NAME``, and a profile may ``extend`` another.  A transition's
  settings are, per field (nested ones too): the built-in values < included
  files' ``defaults`` < this file's ``defaults`` < the profile chain (the
  base profile first) < its own fields.  Profiles of included files merge
  under the includer's, like joint groups.
- ``repeat`` unrolls its body ``times`` times.  In iteration k > 1 every
  transition is renamed ``NAME@k`` (``NAME@k.j`` for nested repeats) and
  warm-starts from its first occurrence (``TransitionSpec.start_from =
  NAME``, not mirrored), or with ``warm: {pick: latest}`` from the most
  recent instance of NAME or of its mirror partner (mirrored when it is the
  partner's).  A transition's own ``warm: {from: NAME, pick: latest}``
  picks the same way.  Each iteration is one walking step
  (``TransitionSpec.step_index``).
- ``mirror`` copies an earlier transition with left and right swapped (each
  cost term by its own rule, :mod:`proprio.tasks.terms`) and warm-starts
  from its mirrored solution.
- The cost terms' keys (``cop``, ``feet``, ``load``, ``torso``,
  ``posture``, ``min_shoe_gap`` and their ``weights``) are resolved by the
  terms themselves (:meth:`proprio.tasks.terms.base.Term.resolve`), in the
  registry's order.

Every failure is a :class:`TaskError` naming the file, line, path inside the
document and the offending value.
"""

from __future__ import annotations

import difflib
import math
import typing
from collections.abc import Callable, Collection, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from proprio.contracts import SIDES, RigLayout, Side
from proprio.sensing.noise import LoadCellAveraging
from proprio.tasks.errors import MISSING, TaskError, format_path
from proprio.tasks.expressions import ExpressionError, parse_expression
from proprio.tasks.limits import (
    MAX_ADVANCE_M,
    MAX_INCLUDE_DEPTH,
    MAX_INCLUDED_FILES,
    MAX_JOINT_ANGLE_RAD,
    MAX_PLAN_STEPS,
    MAX_POSITION_M,
    MAX_TARGET_ANGLE_RAD,
)
from proprio.tasks.mirroring import mirror_joint_name, mirror_posture, other_side
from proprio.tasks.optimizers import (
    OPTIMIZER_KINDS,
    TASK_FILE_CONTEXT,
    OptimizerSettingsBase,
    optimizer_settings,
    renamed_key_hint,
)
from proprio.tasks.plan import (
    CalibrationSpec,
    ConvergenceSpec,
    GoalSpec,
    GuardSpec,
    HardwareChangeSpec,
    MirrorRule,
    Objective,
    Plan,
    PlanStep,
    RetrySpec,
    StanceSpec,
    ToleranceSpec,
    TransitionSpec,
)
from proprio.tasks.registry import TASK_DIR, find_task
from proprio.tasks.schema import (
    BUILTIN_SETTINGS,
    RETRY_REFUSED_KEYS,
    Coupling,
    IncludeItem,
    MeasuredParameter,
    MirrorItem,
    RetrySettings,
    SequenceItem,
    Settings,
    TaskFile,
    TransitionItem,
)
from proprio.tasks.source import PathKey, SourceMap, read_yaml
from proprio.tasks.support import support_polygon
from proprio.tasks.terms import TERMS
from proprio.wording import counted

__all__ = [
    "CONTACT_Z_TOLERANCE_M",
    "LoadedTask",
    "TaskError",
    "deferred_measurements",
    "json_schema",
    "load_task",
    "measured_key",
    "required_measurements",
    "resolve",
    "validate_file",
]

#: A foot whose target z is within this of 0 is planned on the floor (m).
CONTACT_Z_TOLERANCE_M = 1e-3
#: The base foot's target must be this close to the origin (m, rad).
_BASE_TOLERANCE = 1e-9
_SETTINGS_FIELDS = frozenset(Settings.model_fields)
#: Keys of the ``warm`` block that the settings carry (``from`` and ``pick``
#: belong to one transition: they are not inherited).
_WARM_SETTINGS = ("replay",)
#: Whose joint names a transition's retries use (see ``_Resolver._retries``).
_RetryJoints = typing.Literal["as_written", "mirrored"]


# =============================================================================== loading


@dataclass(frozen=True)
class LoadedTask:
    """A structurally valid task file and the files it includes (not yet resolved)."""

    path: Path
    model: TaskFile
    source: SourceMap
    #: path of each ``include`` item in this file -> the included file
    includes: Mapping[PathKey, LoadedTask] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.model.name

    def files(self) -> tuple[Path, ...]:
        """This file and every file it includes, in order, without repeats."""
        out = [self.path]
        for child in self.includes.values():
            out += [f for f in child.files() if f not in out]
        return tuple(out)


def load_task(path: str | Path) -> LoadedTask:
    """Read, validate and compose a task file (a path, or a shipped task name).

    Loading is bounded (:mod:`proprio.tasks.limits`): includes nest at most
    ``MAX_INCLUDE_DEPTH`` deep, a task reads at most ``MAX_INCLUDED_FILES``
    files, and its plan has at most ``MAX_PLAN_STEPS`` steps once unrolled.
    """
    task = _load(find_task(path), stack=(), budget=[MAX_INCLUDED_FILES - 1])
    _count_steps(task, task.model.sequence, ("sequence",))
    return task


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def _include_target(item: IncludeItem, includer: Path, source: SourceMap, at: PathKey) -> Path:
    """The file an include names: in the includer's folder (or below it), or a shipped task.

    Symbolic links count where they lead, so no include reads a file elsewhere.
    """
    try:
        child = find_task(item.task, relative_to=includer.parent)
    except TaskError as exc:
        raise source.error(f"included {exc.problem}", at, item.task) from exc
    target = child.resolve()
    folder = includer.parent.resolve()
    if not (_inside(target, folder) or _inside(target, TASK_DIR)):
        raise source.error(
            f"an include names a task file in this file's folder {folder} (or below it) or a "
            f"shipped task; {target} is neither (it was not read)",
            at,
            item.task,
        )
    return child


def _load(path: Path, stack: tuple[Path, ...], budget: list[int]) -> LoadedTask:
    data, source = read_yaml(path)
    model = _validate(data, source)
    here = path.resolve()
    chain = stack + (here,)
    includes: dict[PathKey, LoadedTask] = {}
    for item_path, item in _include_items(model.sequence, ("sequence",)):
        at = item_path + ("include", "task")
        child = _include_target(item, path, source, at)
        if child.resolve() in chain:
            loop = chain[chain.index(child.resolve()) :] + (child.resolve(),)
            raise source.error("include cycle: " + " -> ".join(p.name for p in loop), at, item.task)
        if len(chain) > MAX_INCLUDE_DEPTH:
            raise source.error(
                f"includes nested deeper than {MAX_INCLUDE_DEPTH} files (the limit of a task)",
                at,
                item.task,
            )
        budget[0] -= 1
        if budget[0] < 0:
            raise source.error(
                f"the task reads more than {MAX_INCLUDED_FILES} files, each include counted "
                f"every time it is included (the limit of a task)",
                at,
                item.task,
            )
        includes[item_path] = _load(child, chain, budget)
    return LoadedTask(path=path, model=model, source=source, includes=includes)


def _count_steps(task: LoadedTask, items: Sequence[SequenceItem], base: PathKey) -> int:
    """The plan steps ``items`` unroll to; TaskError beyond ``MAX_PLAN_STEPS``.

    Counted without unrolling (a repeat multiplies its body's count), so a
    repeat of 1000 x 1000 x 1000 is refused at once.
    """
    n = 0
    for i, item in enumerate(items):
        path = base + (i,)
        if item.repeat is not None:
            body = _count_steps(task, item.repeat.sequence, path + ("repeat", "sequence"))
            n += item.repeat.times * body
        elif item.include is not None:
            child = task.includes[path]
            n += _count_steps(child, child.model.sequence, ("sequence",))
        else:
            n += 1
        if n > MAX_PLAN_STEPS:
            raise task.source.error(
                f"the plan would have more than {MAX_PLAN_STEPS} steps, its repeats unrolled "
                f"and its includes inserted (the limit of a task)",
                path + (str(item.kind),),
            )
    return n


def _include_items(
    items: Sequence[SequenceItem], base: PathKey
) -> Iterator[tuple[PathKey, IncludeItem]]:
    for i, item in enumerate(items):
        if item.include is not None:
            yield base + (i,), item.include
        elif item.repeat is not None:
            yield from _include_items(item.repeat.sequence, base + (i, "repeat", "sequence"))


def _validate(data: object, source: SourceMap) -> TaskFile:
    if not isinstance(data, dict):
        # what the file holds is not shown: it may be any file on the machine
        got = "it is empty" if data is None else f"not a {_yaml_kind(data)}"
        raise source.error(
            f"a task file is a YAML mapping (name, parameters, ..., sequence), {got}", ()
        )
    _refuse_replaced_keys(data, source)
    _refuse_retry_keys(data, source)
    try:
        return TaskFile.model_validate(data, context={TASK_FILE_CONTEXT: True})
    except ValidationError as exc:
        raise _validation_error(exc, data, source) from exc


def _yaml_kind(data: object) -> str:
    """What a YAML document is, in YAML's words (a list, a string, ...)."""
    if isinstance(data, list):
        return "list"
    if isinstance(data, str):
        return "string"
    if isinstance(data, bool):
        return "boolean"
    if isinstance(data, int | float):
        return "number"
    return type(data).__name__


#: Keys the loader refuses -> the ``warm`` key that says the same.
_REPLACED_BY_WARM = {"start_from": "from", "warm_from": "pick", "warm_start": "replay"}


def _warm_suggestion(node: Mapping[str, Any]) -> str:
    """The ``warm:`` block that says what the replaced keys of ``node`` said."""
    parts = [
        f"{new}: {value}" if isinstance(value, str) else f"{new}: {value!r}"
        for old, new in _REPLACED_BY_WARM.items()
        if old in node
        for value in (node[old],)
    ]
    return "warm: {" + ", ".join(parts) + "}"


def _refuse_replaced_keys(data: Mapping[str, Any], source: SourceMap) -> None:
    """A clear error for ``start_from``, ``warm_from`` and ``warm_start``: one ``warm:``
    block replaces the three (in defaults, profiles, transitions, mirrors, repeats)."""

    def check(node: object, path: PathKey) -> None:
        if not isinstance(node, Mapping):
            return
        for key in node:
            if key in _REPLACED_BY_WARM:
                raise source.error(
                    f"{key!r} is replaced by the warm block: write {_warm_suggestion(node)}",
                    path + (key,),
                    node[key],
                )

    def items(seq: object, path: PathKey) -> None:
        if not isinstance(seq, list):
            return
        for i, item in enumerate(seq):
            if not isinstance(item, Mapping):
                continue
            for kind in ("transition", "mirror", "repeat"):
                check(item.get(kind), path + (i, kind))
            repeat = item.get("repeat")
            if isinstance(repeat, Mapping):
                items(repeat.get("sequence"), path + (i, "repeat", "sequence"))

    check(data.get("defaults"), ("defaults",))
    profiles = data.get("profiles")
    if isinstance(profiles, Mapping):
        for name, profile in profiles.items():
            check(profile, ("profiles", name))
    items(data.get("sequence"), ("sequence",))


def _settings_blocks(data: Mapping[str, Any]) -> Iterator[tuple[Mapping[str, Any], PathKey]]:
    """The blocks of a raw task file that hold settings: ``defaults``, each
    profile, each transition and mirror (inside repeats too), with their paths."""

    def items(seq: object, path: PathKey) -> Iterator[tuple[Mapping[str, Any], PathKey]]:
        if not isinstance(seq, list):
            return
        for i, item in enumerate(seq):
            if not isinstance(item, Mapping):
                continue
            for kind in ("transition", "mirror"):
                if isinstance(item.get(kind), Mapping):
                    yield item[kind], path + (i, kind)
            repeat = item.get("repeat")
            if isinstance(repeat, Mapping):
                yield from items(repeat.get("sequence"), path + (i, "repeat", "sequence"))

    if isinstance(data.get("defaults"), Mapping):
        yield data["defaults"], ("defaults",)
    profiles = data.get("profiles")
    if isinstance(profiles, Mapping):
        for name, profile in profiles.items():
            if isinstance(profile, Mapping):
                yield profile, ("profiles", name)
    yield from items(data.get("sequence"), ("sequence",))


#: What a retry may set (the rest is the transition's: the same goals and targets).
_RETRY_KEYS = ", ".join(RetrySettings.model_fields)


def _refuse_retry_keys(data: Mapping[str, Any], source: SourceMap) -> None:
    """A clear error for a retry that would change the goals, the targets, the warm
    start or what a miss does: a retry searches again for the same goals."""
    for block, path in _settings_blocks(data):
        retries = block.get("retries")
        if not isinstance(retries, list):
            continue
        for i, retry in enumerate(retries):
            if not isinstance(retry, Mapping):
                continue
            for key in retry:
                if key in RETRY_REFUSED_KEYS:
                    raise source.error(
                        f"a retry searches again for the transition's goals and targets, so "
                        f"it cannot set {key!r} (a retry sets: {_RETRY_KEYS})",
                        path + ("retries", i, key),
                        retry[key],
                    )


def _clean_loc(loc: Sequence[str | int], data: object, missing: bool) -> PathKey:
    """Keep the parts of a pydantic location that index into the data.

    Pydantic inserts union tags and validator labels (``'measured'``,
    ``'function-after[...]'``, ``'[key]'``) that are not in the document; a
    missing key is kept as the last part.
    """
    node = data
    out: list[str | int] = []
    for i, part in enumerate(loc):
        in_dict = isinstance(node, dict) and part in node
        in_list = isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node)
        if in_dict or in_list:
            out.append(part)
            node = node[part]  # type: ignore[index]
        elif missing and i == len(loc) - 1:
            out.append(part)
    return tuple(out)


def _model_class(annotation: object) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _model_class(arg)
        if found is not None:
            return found
    return None


def _keys_of(cls: type[BaseModel]) -> dict[str, Any]:
    """A model's keys as a task file writes them (aliases: ``from``) -> their fields."""
    return {f.alias or name: f for name, f in cls.model_fields.items()}


def _allowed_keys(loc: Sequence[str | int]) -> list[str]:
    """The keys the model at ``loc`` accepts (for 'did you mean' on unknown keys).

    A discriminated union's tag in the location (``optimizer.trust_region.x``)
    picks the member of that kind.
    """
    cls: type[BaseModel] | None = TaskFile
    for part in loc[:-1]:
        if cls is None or not isinstance(part, str):
            continue
        if part in _keys_of(cls):
            cls = _model_class(_keys_of(cls)[part].annotation)
        elif part in OPTIMIZER_KINDS and issubclass(cls, OptimizerSettingsBase):
            cls = OPTIMIZER_KINDS[part]
    return sorted(_keys_of(cls)) if cls is not None else []


_KINDS = ", ".join(OPTIMIZER_KINDS)


def _validation_error(exc: ValidationError, data: object, source: SourceMap) -> TaskError:
    """Every one of pydantic's errors as a TaskError with a line number, in file order.

    The first problem in the file is the error raised (on one line, the most
    specific one); every other location pydantic found a problem at follows
    it in ``further``, so one run of ``proprio validate`` shows them all.
    """
    seen: set[PathKey] = set()
    scored: list[tuple[int, int, int, PathKey, TaskError]] = []
    for order, err in enumerate(exc.errors(include_url=False)):
        path = _clean_loc(err["loc"], data, err["type"] == "missing")
        if path in seen:
            continue  # one problem per place (a union reports each of its branches)
        seen.add(path)
        mark = source.locate(path)
        line = mark[0] if mark else 0
        scored.append((line, -len(path), order, path, _schema_error(err, path, source)))
    scored.sort(key=lambda s: s[:3])
    (*_, path, first), rest = scored[0], [e for *_, e in scored[1:]]
    return source.error(first.problem, path, first.value, further=rest)


def _schema_error(err: Mapping[str, Any], path: PathKey, source: SourceMap) -> TaskError:
    """One pydantic error as a TaskError: the message a roboticist can act on."""
    message = str(err["msg"]).removeprefix("Value error, ")
    value: object = err.get("input", MISSING)
    if err["type"] == "missing":
        message = f"missing required key {path[-1]!r}"
        value = MISSING
    elif err["type"] == "extra_forbidden":
        key = str(path[-1]) if path else "?"
        allowed = _allowed_keys(err["loc"])
        close = difflib.get_close_matches(key, allowed, n=1)
        message = f"unknown key {key!r}"
        renamed = renamed_key_hint(key)
        if renamed:
            message += f"; {renamed}"
        elif close:
            message += f"; did you mean {close[0]!r}?"
        elif allowed:
            message += f"; allowed keys: {', '.join(allowed)}"
        value = key
    elif "[key]" in err["loc"]:
        value = path[-1] if path else value
    elif err["type"] == "union_tag_not_found":
        message = f"missing key 'kind': an optimizer block names its kind ({_KINDS})"
    elif err["type"] == "union_tag_invalid":
        kind = err.get("input", {}).get("kind") if isinstance(err.get("input"), dict) else None
        message = f"unknown optimizer kind {kind!r}; the kinds are {_KINDS}"
        value = kind
    return source.error(message, path, value)


def json_schema() -> dict[str, Any]:
    """The JSON Schema of a task file, for editors (``proprio schema``)."""
    schema = TaskFile.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "proprio task file"
    return schema


# ================================================================================ scope


@dataclass(frozen=True)
class _At:
    """A place in a task file: errors raised here carry its file, line and path."""

    source: SourceMap
    path: PathKey

    def child(self, *parts: str | int) -> _At:
        return _At(self.source, self.path + parts)

    def error(self, problem: str, value: object = MISSING) -> TaskError:
        return self.source.error(problem, self.path, value)

    def describe(self) -> str:
        mark = self.source.locate(self.path)
        line = f":{mark[0]}" if mark else ""
        return f"{self.source.file}{line} ({format_path(self.path)})"


@dataclass(frozen=True)
class _Param:
    definition: MeasuredParameter | float | str
    at: _At
    #: names this definition may refer to: earlier in its file, or included
    visible: frozenset[str]


@dataclass(frozen=True)
class _ProfileDef:
    settings: dict[str, Any]
    extends: str | None
    at: _At


@dataclass
class _Scope:
    """Everything a task and its includes define, merged (the includer wins)."""

    params: dict[str, _Param] = field(default_factory=dict)
    groups: dict[str, tuple[list[str], _At]] = field(default_factory=dict)
    defaults: dict[str, Any] = field(default_factory=dict)
    profiles: dict[str, _ProfileDef] = field(default_factory=dict)
    start_posture: dict[str, tuple[float, _At]] = field(default_factory=dict)
    #: a robot posture named as the start posture (``start_posture: stand``)
    start_posture_name: tuple[str, _At] | None = None
    mirror: dict[str, Any] = field(default_factory=dict)
    mirror_at: _At | None = None
    driver_options: dict[str, dict[str, str]] = field(default_factory=dict)
    sensing: dict[str, Any] = field(default_factory=dict)
    #: every ``retries`` list of a ``defaults`` or a profile, and where it is written
    declared_retries: list[tuple[list[dict[str, Any]], _At]] = field(default_factory=list)
    start_stance: dict[str, Any] = field(default_factory=dict)

    def absorb(self, other: _Scope) -> None:
        """Merge ``other`` over this scope."""
        self.params.update(other.params)
        self.groups.update(other.groups)
        self.defaults = _merge_settings(self.defaults, other.defaults)
        self.profiles.update(other.profiles)
        if other.start_posture_name is not None:
            # a named posture replaces the included file's whole start posture
            self.start_posture = {}
            self.start_posture_name = other.start_posture_name
        self.start_posture.update(other.start_posture)
        self.mirror.update(other.mirror)
        self.mirror_at = other.mirror_at or self.mirror_at
        for driver, options in other.driver_options.items():
            self.driver_options.setdefault(driver, {}).update(options)
        self.sensing.update(other.sensing)
        self.declared_retries.extend(other.declared_retries)
        self.start_stance.update(other.start_stance)


def _deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


#: Optimizer settings every kind takes (the noise handling): kept across a change of kind.
_COMMON_OPTIMIZER_FIELDS = frozenset(OptimizerSettingsBase.model_fields)


def _merge_settings(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """Per-transition settings ``over`` merged over ``base``, field by field.

    An ``optimizer`` block names its kind: it merges over the inherited
    block of the same kind; over one of another kind it keeps only the
    settings every kind takes (``noise``), and the rest start from the new
    kind's defaults.
    """
    out = _deep_merge(base, {k: v for k, v in over.items() if k != "optimizer"})
    if "optimizer" in over:
        inherited = base.get("optimizer") or {}
        own = over["optimizer"]
        if inherited.get("kind") != own.get("kind"):
            inherited = {k: v for k, v in inherited.items() if k in _COMMON_OPTIMIZER_FIELDS}
        out["optimizer"] = _deep_merge(inherited, own)
    return out


def _averaging(sensing: Mapping[str, Any]) -> LoadCellAveraging | None:
    """The task's ``sensing`` settings (includes merged) as the sensor's averaging rule."""
    if not sensing:
        return None
    return LoadCellAveraging(
        max_noise_n=float(sensing["max_loadcell_noise_n"]),
        max_readings=int(sensing["max_loadcell_readings"]),
    )


#: Quantities that give the foot spacing, and the factor from each to the spacing.
_SPACING_QUANTITIES: dict[str, float] = {"foot_spacing": 1.0, "half_foot_spacing": 2.0}


def _nominal_spacing(scope: _Scope, first: str | None) -> float | None:
    """The nominal of the task's measured foot spacing (m): of a parameter
    measured at start, else of one measured as the first transition ``first``
    starts (its stance is the start stance); None without either."""
    for when in (None, first):
        for p in scope.params.values():
            d = p.definition
            measured = isinstance(d, MeasuredParameter) and d.at == when
            if measured and d.measure in _SPACING_QUANTITIES:
                return _SPACING_QUANTITIES[d.measure] * float(d.nominal)
    return None


def _start_stance(scope: _Scope, first: str | None) -> StanceSpec:
    """The task's ``start_stance`` (includes merged; what it leaves out, the defaults)."""
    raw = scope.start_stance
    given: dict[str, float] = {}
    if "spacing_tolerance_mm" in raw:
        given["spacing_tolerance_m"] = float(raw["spacing_tolerance_mm"]) / 1000.0
    for key in ("max_shoe_tilt_rad", "min_load_share"):
        if key in raw:
            given[key] = float(raw[key])
    return StanceSpec(spacing_m=_nominal_spacing(scope, first), **given)


def _convergence(raw: dict[str, Any]) -> ConvergenceSpec:
    """The merged ``convergence`` settings as a spec (the tolerances nested)."""
    rest = {k: v for k, v in raw.items() if k != "tolerance"}
    tol = raw.get("tolerance")
    return ConvergenceSpec(**rest, tolerance=None if not tol else ToleranceSpec(**tol))


def _overrides(item: BaseModel) -> dict[str, Any]:
    """The settings a model sets explicitly (None means "inherit")."""
    out = item.model_dump(include=set(_SETTINGS_FIELDS), exclude_none=True, exclude_unset=True)
    if "warm" in out:
        out["warm"] = {k: v for k, v in out["warm"].items() if k in _WARM_SETTINGS}
        if not out["warm"]:
            del out["warm"]
    return out


def _collect(task: LoadedTask) -> _Scope:
    scope = _Scope()
    for child in task.includes.values():
        scope.absorb(_collect(child))
    model, src = task.model, task.source
    own = _Scope()
    included = frozenset(scope.params)
    earlier: list[str] = []
    for name, definition in model.parameters.items():
        own.params[name] = _Param(
            definition, _At(src, ("parameters", name)), included | frozenset(earlier)
        )
        earlier.append(name)
    own.groups = {
        name: (list(joints), _At(src, ("joint_groups", name)))
        for name, joints in model.joint_groups.items()
    }
    if model.defaults is not None:
        own.defaults = _overrides(model.defaults)
    own.profiles = {
        name: _ProfileDef(_overrides(profile), profile.extends, _At(src, ("profiles", name)))
        for name, profile in model.profiles.items()
    }
    for settings, at in [
        (own.defaults, _At(src, ("defaults",))),
        *((p.settings, p.at) for p in own.profiles.values()),
    ]:
        if settings.get("retries"):
            own.declared_retries.append((settings["retries"], at.child("retries")))
    if isinstance(model.start_posture, str):
        own.start_posture_name = (model.start_posture, _At(src, ("start_posture",)))
    else:
        own.start_posture = {
            joint: (angle, _At(src, ("start_posture", joint)))
            for joint, angle in model.start_posture.items()
        }
    if model.mirror is not None:
        own.mirror = model.mirror.model_dump(exclude_none=True)
        own.mirror_at = _At(src, ("mirror",))
    own.driver_options = {d: dict(o) for d, o in model.driver_options.items()}
    if model.sensing is not None:
        own.sensing = model.sensing.model_dump()
    if model.start_stance is not None:
        own.start_stance = model.start_stance.model_dump(exclude_unset=True)
    scope.absorb(own)
    return scope


def required_measurements(task: LoadedTask) -> frozenset[str]:
    """The quantities the runner must measure before :func:`resolve` (e.g. foot_spacing).

    Parameters measured ``at`` a transition are not among them
    (:func:`deferred_measurements`).
    """
    return frozenset(
        p.definition.measure
        for p in _collect(task).params.values()
        if isinstance(p.definition, MeasuredParameter) and p.definition.at is None
    )


def deferred_measurements(task: LoadedTask) -> dict[str, frozenset[str]]:
    """Transition name -> the quantities measured when it starts (``measure: ..., at: NAME``)."""
    return {name: frozenset(q) for name, q in _deferred(_collect(task)).items()}


def _deferred(scope: _Scope) -> dict[str, tuple[str, ...]]:
    """Transition name -> the quantities its ``at:`` parameters measure, sorted."""
    out: dict[str, set[str]] = {}
    for p in scope.params.values():
        d = p.definition
        if isinstance(d, MeasuredParameter) and d.at is not None:
            out.setdefault(d.at, set()).add(d.measure)
    return {name: tuple(sorted(q)) for name, q in out.items()}


def measured_key(quantity: str, at: str | None = None) -> str:
    """The key of a measured value in ``resolve(measured=...)`` and ``plan.json``.

    ``foot_spacing`` when measured at start, ``foot_spacing@cal_start`` when
    measured as transition ``cal_start`` starts.
    """
    return quantity if at is None else f"{quantity}@{at}"


# =========================================================================== parameters


def _hint(name: str, known: Collection[str], what: str = "parameters") -> str:
    """'; did you mean ...?' with the closest names, else the list of known ones."""
    close = difflib.get_close_matches(name, list(known), n=3)
    if close:
        return f"; did you mean {', '.join(repr(c) for c in close)}?"
    return f"; known {what}: {', '.join(sorted(known))}" if known else f"; no {what} are defined"


#: quantity -> (another quantity that gives it, factor from that one to this one)
_EQUIVALENT_QUANTITIES: dict[str, tuple[str, float]] = {
    "half_foot_spacing": ("foot_spacing", 0.5),
    "foot_spacing": ("half_foot_spacing", 2.0),
}


def _measured_value(
    quantity: str, measured: Mapping[str, float], at: str | None = None
) -> float | None:
    key = measured_key(quantity, at)
    if key in measured:
        return float(measured[key])
    if quantity in _EQUIVALENT_QUANTITIES:
        other, factor = _EQUIVALENT_QUANTITIES[quantity]
        if measured_key(other, at) in measured:
            return factor * float(measured[measured_key(other, at)])
    return None


def _evaluate_parameters(
    scope: _Scope,
    measured: Mapping[str, float] | None,
    shift: Mapping[str, float] | None = None,
) -> dict[str, float]:
    """Every parameter's value.  A parameter measured ``at`` a transition takes
    its measured value when ``measured`` has it, else its nominal (the runner
    measures it when that transition starts and resolves again).  ``shift``:
    parameter -> an amount added to it (how :func:`_check_deferred` finds the
    transitions that use it)."""
    values: dict[str, float] = {}
    active: list[str] = []

    def compute(name: str, entry: _Param) -> float:
        d = entry.definition
        if isinstance(d, MeasuredParameter) and d.at is not None:
            got = _measured_value(d.measure, measured or {}, d.at)
            value = d.nominal if got is None else got
            if not math.isfinite(value):
                raise entry.at.error(f"measured {d.measure} is not finite", value)
            return value + (shift or {}).get(name, 0.0)
        if isinstance(d, MeasuredParameter):
            if measured is None:
                return d.nominal
            value = _measured_value(d.measure, measured)
            if value is None:
                raise entry.at.error(
                    f"missing measured parameter: the runner did not measure {d.measure!r} "
                    f"(measured: {', '.join(sorted(measured)) or 'nothing'})",
                    d.model_dump(),
                )
            if not math.isfinite(value):
                raise entry.at.error(f"measured {d.measure} is not finite", value)
            return value
        if isinstance(d, float):
            return d
        expr = parse_expression(d)
        for used in expr.names:
            if used not in entry.visible:
                if used in scope.params:
                    problem = (
                        f"parameter {used!r} is used before it is defined "
                        f"(a parameter may only refer to earlier ones)"
                    )
                else:
                    problem = f"unknown parameter {used!r}{_hint(used, entry.visible)}"
                raise entry.at.error(problem, d)
            value_of(used)
        try:
            return expr.evaluate(values)
        except ExpressionError as exc:
            raise entry.at.error(str(exc), d) from exc

    def value_of(name: str) -> float:
        if name in values:
            return values[name]
        entry = scope.params[name]
        if name in active:
            loop = " -> ".join(active[active.index(name) :] + [name])
            raise entry.at.error(
                f"parameters refer to each other in a cycle: {loop}", entry.definition
            )
        active.append(name)
        try:
            values[name] = compute(name, entry)
        finally:
            active.pop()
        return values[name]

    for name in scope.params:
        value_of(name)
    return {name: values[name] for name in scope.params}


# ============================================================================ resolving


class _StepCounter:
    """``step_index``: a new walking step at every repeat iteration and after a repeat."""

    def __init__(self) -> None:
        self.index = 0
        self.used = False

    def boundary(self) -> None:
        if self.used:
            self.index += 1
            self.used = False

    def take(self) -> int:
        self.used = True
        return self.index


@dataclass(frozen=True)
class _Resolved:
    spec: TransitionSpec
    settings: dict[str, Any]
    at: _At


def _instance_name(name: str, iterations: tuple[int, ...]) -> str:
    """``a_b`` in the first iteration, ``a_b@2`` (``a_b@1.2`` nested) in later ones."""
    if all(k == 1 for k in iterations):
        return name
    return f"{name}@{'.'.join(str(k) for k in iterations)}"


def _motion_name(name: str) -> str:
    """The motion an instance name repeats: ``a_b`` for ``a_b@2`` (the inverse of
    :func:`_instance_name`; the schema keeps '@' out of the names a file gives)."""
    return name.split("@", 1)[0]


def _joint_limits(value: object) -> tuple[float, float]:
    """(lower, upper) from a tuple or from a driver's JointLimit-like object."""
    if hasattr(value, "lower_rad") and hasattr(value, "upper_rad"):
        return float(value.lower_rad), float(value.upper_rad)  # type: ignore[attr-defined]
    lo, hi = value  # type: ignore[misc]
    return float(lo), float(hi)


class _TermContext:
    """How a cost term evaluates and checks its keys in one item
    (:class:`proprio.tasks.terms.base.ResolveContext`)."""

    def __init__(self, resolver: _Resolver, at: _At) -> None:
        self._resolver = resolver
        self._at = at

    def number(self, raw: float | str, *path: str | int) -> float:
        return self._resolver._eval(raw, self._at.child(*path))

    def joint(self, name: str, *path: str | int) -> str:
        return self._resolver._joint(name, self._at.child(*path))

    def error(self, problem: str, value: object, *path: str | int) -> TaskError:
        return self._at.child(*path).error(problem, value)

    def start_angle(self, joint: str) -> float | None:
        return self._resolver.start_posture.get(joint)


class _Resolver:
    """Walks the composed sequence once and builds the plan's steps."""

    def __init__(
        self,
        scope: _Scope,
        values: dict[str, float],
        joint_names: Collection[str],
        rig: RigLayout,
        rule: MirrorRule,
    ) -> None:
        self.scope = scope
        self.values = values
        self.joints = frozenset(joint_names)
        self.joint_list = sorted(self.joints)
        self.rig = rig
        self.rule = rule
        self.base_settings = _merge_settings(BUILTIN_SETTINGS, scope.defaults)
        self.steps: list[PlanStep] = []
        #: the resolved start posture (``posture: [JOINT, ...]`` targets its angles)
        self.start_posture: dict[str, float] = {}
        self.by_name: dict[str, _Resolved] = {}
        self.counter = _StepCounter()
        #: (motion, instance name) of every transition so far, in order (see
        #: :func:`_motion_name`)
        self.instances: list[tuple[str, str]] = []
        #: motion -> the motions it mirrors or that mirror it
        self.partners: dict[str, set[str]] = {}
        #: the innermost repeat's ``warm.pick`` ("first" outside any repeat)
        self.repeat_pick = "first"
        #: profile name -> its settings over the profiles it extends
        self.profile_settings: dict[str, dict[str, Any]] = {}

    # -- walking

    def run(
        self,
        task: LoadedTask,
        items: Sequence[SequenceItem],
        base: PathKey,
        iterations: tuple[int, ...],
    ) -> None:
        for i, item in enumerate(items):
            path = base + (i,)
            kind = item.kind
            assert kind is not None  # the schema guarantees one key
            at = _At(task.source, path + (kind,))
            if item.transition is not None:
                self._add(self._transition(item.transition, at, iterations))
            elif item.mirror is not None:
                self._add(self._mirror(item.mirror, at, iterations))
            elif item.repeat is not None:
                warm = item.repeat.warm
                pick = "first" if warm is None or warm.pick is None else warm.pick
                outer, self.repeat_pick = self.repeat_pick, pick
                for k in range(1, item.repeat.times + 1):
                    self.counter.boundary()
                    self.run(
                        task, item.repeat.sequence, path + ("repeat", "sequence"), iterations + (k,)
                    )
                self.counter.boundary()
                self.repeat_pick = outer
            elif item.include is not None:
                child = task.includes[path]
                self.run(child, child.model.sequence, ("sequence",), iterations)
            elif item.calibration is not None:
                c = item.calibration
                self.steps.append(
                    PlanStep(
                        calibration=CalibrationSpec(
                            kind=c.kind,
                            source=c.source,
                            samples_per_posture=c.samples_per_posture,
                            test_fraction=c.test_fraction,
                            weights=tuple(c.weights),
                        )
                    )
                )
            elif item.hardware_change is not None:
                self.steps.append(
                    PlanStep(
                        hardware_change=HardwareChangeSpec(
                            description=item.hardware_change.description
                        )
                    )
                )

    def _add(self, resolved: _Resolved) -> None:
        self.by_name[resolved.spec.name] = resolved
        self.instances.append((_motion_name(resolved.spec.name), resolved.spec.name))
        self.steps.append(PlanStep(transition=resolved.spec))

    def _repeat_source(self, motion: str) -> tuple[str, bool]:
        """(start_from, mirror) of a later iteration of ``motion`` (see ``warm.pick``)."""
        if self.repeat_pick == "latest":
            return self._latest(motion)
        return motion, False

    def _latest(self, motion: str) -> tuple[str, bool]:
        """(name, mirrored) of the latest instance of ``motion`` or of its mirror so far."""
        family = {motion} | self.partners.get(motion, set())
        for earlier, name in reversed(self.instances):
            if earlier in family:
                return name, earlier != motion
        return motion, False

    # -- profiles

    def profile(self, name: str, at: _At) -> dict[str, Any]:
        """The settings of profile ``name`` (referred to at ``at``), over its bases."""
        if name not in self.scope.profiles:
            raise at.error(
                f"unknown profile {name!r}{_hint(name, self.scope.profiles, 'profiles')}", name
            )
        return self._profile_chain(name, ())

    def _profile_chain(self, name: str, active: tuple[str, ...]) -> dict[str, Any]:
        if name in self.profile_settings:
            return self.profile_settings[name]
        entry = self.scope.profiles[name]
        chain = active + (name,)
        base: dict[str, Any] = {}
        if entry.extends is not None:
            at = entry.at.child("extends")
            if entry.extends in chain:
                loop = " -> ".join(chain[chain.index(entry.extends) :] + (entry.extends,))
                raise at.error(f"profiles extend each other in a cycle: {loop}", entry.extends)
            if entry.extends not in self.scope.profiles:
                raise at.error(
                    f"unknown profile {entry.extends!r}"
                    f"{_hint(entry.extends, self.scope.profiles, 'profiles')}",
                    entry.extends,
                )
            base = self._profile_chain(entry.extends, chain)
        self.profile_settings[name] = _merge_settings(base, entry.settings)
        return self.profile_settings[name]

    def _stated(self, item: TransitionItem | MirrorItem, at: _At) -> dict[str, Any]:
        """The settings ``item`` states: its profile's, under its own fields."""
        chain = {} if item.profile is None else self.profile(item.profile, at.child("profile"))
        return _merge_settings(chain, _overrides(item))

    # -- checks shared by transitions and mirrors

    def _unique(self, name: str, at: _At) -> None:
        if name in self.by_name:
            first = self.by_name[name].at
            raise at.error(
                f"duplicate transition name {name!r} (first defined at {first.describe()})", name
            )

    def _reference(self, ref: str, at: _At, what: str) -> _Resolved:
        if ref not in self.by_name:
            known = list(self.by_name)
            close = difflib.get_close_matches(ref, known, n=3)
            hint = (
                f"; did you mean {', '.join(repr(c) for c in close)}?"
                if close
                else (f"; defined so far: {', '.join(known)}" if known else "; none is defined yet")
            )
            raise at.error(f"{what} names no earlier transition{hint}", ref)
        return self.by_name[ref]

    def _eval(self, value: float | str, at: _At) -> float:
        if isinstance(value, float):
            return value
        expr = parse_expression(value)
        for name in expr.names:
            if name not in self.values:
                raise at.error(f"unknown parameter {name!r}{_hint(name, self.values)}", value)
        try:
            return expr.evaluate(self.values)
        except ExpressionError as exc:
            raise at.error(str(exc), value) from exc

    def _joint(self, name: str, at: _At) -> str:
        if name not in self.joints:
            close = difflib.get_close_matches(name, self.joint_list, n=3)
            hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
            raise at.error(f"unknown joint {name!r}{hint}", name)
        return name

    def _joint_set(self, joints: str | list[str], at: _At) -> tuple[str, ...]:
        if isinstance(joints, str):
            if joints not in self.scope.groups:
                extra = (
                    f" ({joints!r} is a joint: write [{joints}] for a single joint)"
                    if joints in self.joints
                    else ""
                )
                raise at.error(
                    f"unknown joint group {joints!r}{extra}"
                    f"{_hint(joints, self.scope.groups, 'joint groups')}",
                    joints,
                )
            return tuple(self.scope.groups[joints][0])  # members checked in resolve()
        seen: set[str] = set()
        for i, name in enumerate(joints):
            self._joint(name, at.child(i))
            if name in seen:
                raise at.child(i).error(f"joint {name!r} is listed twice", name)
            seen.add(name)
        return tuple(joints)

    def _coupled(
        self, raw: Mapping[str, Any] | None, joints: tuple[str, ...], at: _At
    ) -> tuple[tuple[str, str, float], ...]:
        """``coupled:`` as ``(follower, leader, ratio)``: followers are known joints
        that are not searched, leaders are searched joints."""
        if not raw:
            return ()
        out = []
        for follower, c in raw.items():
            self._joint(follower, at.child(follower))
            if follower in joints:
                raise at.child(follower).error(
                    f"{follower!r} is searched in this transition, so it cannot also follow "
                    f"{c.joint!r}; leave it out of joints or out of coupled",
                    follower,
                )
            if c.joint not in joints:
                raise at.child(follower, "joint").error(
                    f"{follower!r} must follow one of the searched joints {list(joints)}", c.joint
                )
            if c.ratio == 0.0:
                raise at.child(follower, "ratio").error(
                    "a ratio of 0 holds the joint still: leave it out of coupled", c.ratio
                )
            out.append((follower, c.joint, float(c.ratio)))
        return tuple(out)

    def _mirrored_couplings(
        self, couplings: Mapping[str, Coupling], at: _At, value: object = MISSING
    ) -> dict[str, Coupling]:
        """``couplings`` (follower -> leader and ratio) for the other leg: both names
        mirrored, and the ratio negated where one of the two joints is negated."""
        out: dict[str, Coupling] = {}
        for follower, c in couplings.items():
            mirrored = mirror_joint_name(follower, self.rule)
            if mirrored not in self.joints:
                raise at.error(
                    f"the mirror of coupled joint {follower!r} is {mirrored!r}, which the robot "
                    f"does not have{_hint(mirrored, self.joint_list, 'joints')}",
                    dict(couplings) if value is MISSING else value,
                )
            # a reflection negates roll/yaw joints: the ratio keeps its sign when both
            # joints (or neither) are negated
            flip = mirror_posture({follower: 1.0, c.joint: 1.0}, self.rule)
            leader = mirror_joint_name(c.joint, self.rule)
            out[mirrored] = Coupling(joint=leader, ratio=c.ratio * flip[mirrored] * flip[leader])
        return out

    @staticmethod
    def _check_coupled_steps(
        coupled: tuple[tuple[str, str, float], ...],
        settings: Mapping[str, Any],
        at: Callable[[str], _At],
    ) -> None:
        """A follower moves ``|ratio|`` times its leader's probe: that must stay
        within ``max_step_rad`` (``at(follower)`` is where the ratio was written)."""
        h, step = float(settings["perturbation_rad"]), float(settings["max_step_rad"])
        for follower, leader, ratio in coupled:
            if abs(ratio) * h > step * (1.0 + 1e-9):
                raise at(follower).error(
                    f"{follower!r} follows {leader!r} by |ratio| {abs(ratio):g}: a probe of "
                    f"perturbation_rad {h:g} would move it {abs(ratio) * h:g} rad, more than "
                    f"max_step_rad {step:g}; lower the ratio or perturbation_rad "
                    f"(at most {step / abs(ratio):g} rad) or raise max_step_rad",
                    ratio,
                )

    def _check_objective(
        self, objective: Objective, at: _At, cop_at: _At, cop_value: object
    ) -> None:
        base = objective.base_side
        target = objective.feet_targets.get(base)
        if target is not None:
            x, y, z, _, _, yaw = target
            if max(abs(x), abs(y), abs(z), abs(yaw)) > _BASE_TOLERANCE:
                raise at.child("feet", base).error(
                    f"the {base} foot is the floating base, so its target position and yaw "
                    f"must be 0 (only roll and pitch may be set)",
                    list(target),
                )
        if objective.cop_target_m is None:
            return
        placements: dict[Side, tuple[float, float, float]] = {}
        for side in SIDES:
            t = objective.feet_targets.get(side)
            if t is None:
                if side == base:
                    placements[side] = (0.0, 0.0, 0.0)
            elif abs(t[2]) <= CONTACT_Z_TOLERANCE_M:
                placements[side] = (t[0], t[1], t[5])
        cx, cy = objective.cop_target_m
        if not placements:
            raise cop_at.error(
                "a CoP target needs a foot on the floor, but every foot target is lifted", cop_value
            )
        polygon = support_polygon(self.rig, placements)
        if not polygon.contains((cx, cy)):
            raise cop_at.error(
                f"CoP target [{cx:.4f}, {cy:.4f}] m is outside the support polygon "
                f"({polygon.describe()}; {1000 * polygon.distance_outside((cx, cy)):.1f} mm "
                f"outside)",
                cop_value,
            )

    def _spec(
        self,
        *,
        name: str,
        joints: tuple[str, ...],
        objective: Objective,
        settings: dict[str, Any],
        start_from: str | None,
        mirror: bool,
        advance: float,
        iterations: tuple[int, ...],
        first_name: str,
        at: _At,
        coupled: tuple[tuple[str, str, float], ...] = (),
        retry_joints: _RetryJoints = "as_written",
    ) -> TransitionSpec:
        if not all(k == 1 for k in iterations):
            start_from, mirror = self._repeat_source(first_name)
        convergence = settings["convergence"]
        if start_from is not None and settings.get("warm_convergence"):
            convergence = _deep_merge(convergence, settings["warm_convergence"])
        optimizer = optimizer_settings(**settings["optimizer"])
        guards = GuardSpec(**settings.get("guards", {}))
        if guards.rejects_trials and optimizer.kind != "trust_region":
            raise at.child("guards").error(
                "guards that reject probes and trials (free_load_max, min_plate_gap_mm, "
                "support_slip_max_mm, free_slip_max_mm) need optimizer kind trust_region, "
                "whose model can leave a point out; this transition's optimizer is "
                f"{optimizer.kind!r}",
                settings["guards"],
            )
        retries = self._retries(settings, joints, coupled, objective, optimizer, at, retry_joints)
        return TransitionSpec(
            name=name,
            joints=joints,
            objective=objective,
            perturbation_rad=float(settings["perturbation_rad"]),
            max_step_rad=float(settings["max_step_rad"]),
            optimizer=optimizer_settings(**settings["optimizer"]),
            convergence=_convergence(convergence),
            goals=GoalSpec(**settings["goals"]),
            start_from=start_from,
            mirror=mirror,
            warm_start=settings["warm"]["replay"],
            step_index=self.counter.take(),
            planned_advance_m=advance,
            coupled=coupled,
            retries=retries,
            on_miss=settings.get("on_miss", "stop"),
            guards=guards,
            max_entry_error_mm=settings.get("max_entry_error_mm"),
        )

    def _retries(
        self,
        settings: Mapping[str, Any],
        joints: tuple[str, ...],
        coupled: tuple[tuple[str, str, float], ...],
        objective: Objective,
        optimizer: OptimizerSettingsBase,
        at: _At,
        retry_joints: _RetryJoints,
    ) -> tuple[RetrySpec, ...]:
        """The transition's retries (``retries``, cut to ``attempts``) as specs.

        ``retry_joints``: "as_written" when the retries were written for this
        transition's joints; "mirrored" when a mirror inherits them from the
        transition it mirrors (their joints are the other leg's).  The joint
        names were checked where the retries were written.
        """
        raw = list(settings.get("retries") or [])
        attempts = settings.get("attempts")
        if attempts is not None:
            if attempts > 1 + len(raw):
                raise at.child("attempts").error(
                    f"{attempts} attempts need {attempts - 1} retries, but the transition "
                    f"declares {counted(len(raw), 'retry', 'retries')} "
                    f"(at most {counted(1 + len(raw), 'attempt')})",
                    attempts,
                )
            raw = raw[: attempts - 1]
        cold = dict(settings["convergence"])
        out = []
        for i, r in enumerate(raw):
            here = at.child("retries", i)
            label = r["label"]
            names: tuple[str, ...] | None = None
            if r.get("joints") is not None:
                names = self._joint_set(r["joints"], here.child("joints"))
                if retry_joints == "mirrored":
                    names = tuple(mirror_joint_name(j, self.rule) for j in names)
                    for j in names:
                        if j not in self.joints:
                            raise here.child("joints").error(
                                f"retry {label!r}: the mirror of its joints names {j!r}, which "
                                f"the robot does not have",
                                list(names),
                            )
            retry_coupled: tuple[tuple[str, str, float], ...] | None = None
            if r.get("coupled") is not None:
                raw_coupled = {f: Coupling.model_validate(c) for f, c in r["coupled"].items()}
                if retry_joints == "mirrored":
                    raw_coupled = self._mirrored_couplings(raw_coupled, here.child("coupled"))
                retry_coupled = self._coupled(
                    raw_coupled, names if names is not None else joints, here.child("coupled")
                )
                step_settings = {
                    "perturbation_rad": r.get("perturbation_rad") or settings["perturbation_rad"],
                    "max_step_rad": r.get("max_step_rad") or settings["max_step_rad"],
                }
                self._check_coupled_steps(
                    retry_coupled,
                    step_settings,
                    lambda f, here=here: here.child("coupled", f, "ratio"),
                )
            if names is not None and retry_coupled is None:
                for follower, leader, _ in coupled:
                    if leader not in names or follower in names:
                        raise here.child("joints").error(
                            f"retry {label!r} searches {list(names)}, but the transition's "
                            f"coupled joint {follower!r} follows {leader!r}: a retry's joints "
                            "must include every coupled joint's leader and none of the "
                            "followers",
                            list(names),
                        )
            if r.get("probes") is not None and "probes" not in type(optimizer).model_fields:
                raise here.child("probes").error(
                    f"retry {label!r} sets probes, which optimizer kind {optimizer.kind!r} "
                    "does not have (trust_region does)",
                    r["probes"],
                )
            weights: dict[str, Any] = {}
            if r.get("weights"):
                merged = _deep_merge(settings["weights"], r["weights"])
                weights = {
                    term.name: term.weight(merged)
                    for term in TERMS
                    if term.name in objective.terms
                    and term.weight(merged) != objective.terms[term.name].weight
                }
            convergence = dict(cold)
            if r.get("max_updates") is not None:
                convergence["max_updates"] = r["max_updates"]
            out.append(
                RetrySpec(
                    label=label,
                    convergence=_convergence(convergence),
                    restart=r.get("restart") or "here",
                    perturbation_rad=r.get("perturbation_rad"),
                    max_step_rad=r.get("max_step_rad"),
                    probes=r.get("probes"),
                    joints=names,
                    coupled=retry_coupled,
                    weights=weights,
                )
            )
        return tuple(out)

    # -- items

    def _transition(self, t: TransitionItem, at: _At, iterations: tuple[int, ...]) -> _Resolved:
        name = _instance_name(t.name, iterations)
        self._unique(name, at.child("name"))
        joints = self._joint_set(t.joints, at.child("joints"))
        settings = _merge_settings(self.base_settings, self._stated(t, at))
        ctx = _TermContext(self, at)
        terms: dict[str, Any] = {}
        for term in TERMS:
            values = {k: getattr(t, k) for k in term.item_fields()}
            values.update({k: settings.get(k) for k in term.setting_fields()})
            spec = term.resolve(values, settings["weights"], ctx)
            if spec is not None:
                terms[term.name] = spec
        objective = Objective(base_side=t.base, terms=terms)
        advance = self._eval(t.advance_m, at.child("advance_m"))
        _check_bounds(objective, advance, at)
        self._check_objective(
            objective, at, at.child("cop"), None if t.cop is None else list(t.cop)
        )
        start_from = None if t.warm is None else t.warm.from_
        pick = None if t.warm is None else t.warm.pick
        mirror = False
        if start_from is not None:
            self._reference(start_from, at.child("warm", "from"), "warm.from")
            if pick == "latest":
                start_from, mirror = self._latest(_motion_name(start_from))
        elif pick is not None:
            raise at.child("warm", "pick").error(
                "warm.pick says which solution of warm.from to start from: give warm.from too",
                pick,
            )
        spec = self._spec(
            name=name,
            joints=joints,
            objective=objective,
            settings=settings,
            start_from=start_from,
            mirror=mirror,
            advance=advance,
            iterations=iterations,
            first_name=t.name,
            at=at,
            coupled=self._coupled(t.coupled, joints, at.child("coupled")),
        )
        self._check_coupled_steps(spec.coupled, settings, lambda f: at.child("coupled", f, "ratio"))
        return _Resolved(spec, settings, at)

    def _mirror(self, m: MirrorItem, at: _At, iterations: tuple[int, ...]) -> _Resolved:
        name = _instance_name(m.name, iterations)
        self._unique(name, at.child("name"))
        original = self._reference(m.of, at.child("of"), "mirror.of")
        partner = _motion_name(m.of)
        self.partners.setdefault(m.name, set()).add(partner)
        self.partners.setdefault(partner, set()).add(m.name)
        joints = []
        for joint in original.spec.joints:
            mirrored = mirror_joint_name(joint, self.rule)
            if mirrored not in self.joints:
                raise at.child("of").error(
                    f"the mirror of joint {joint!r} is {mirrored!r}, which the robot does not "
                    f"have{_hint(mirrored, self.joint_list, 'joints')}",
                    m.of,
                )
            joints.append(mirrored)
        stated = self._stated(m, at)
        settings = _merge_settings(original.settings, stated)
        # each term mirrors the original's spec by its own rule; a key the mirror
        # item states itself (or through its profile) is taken as written
        ctx = _TermContext(self, at)
        terms: dict[str, Any] = {}
        for term in TERMS:
            spec = term.resolve_mirror(
                original.spec.objective.term(term.name),
                {k: stated.get(k) for k in term.setting_fields()},
                {k: settings.get(k) for k in term.setting_fields()},
                settings["weights"],
                ctx,
                self.rule,
            )
            if spec is not None:
                terms[term.name] = spec
        objective = Objective(base_side=other_side(original.spec.objective.base_side), terms=terms)
        self._check_objective(objective, at, at.child("of"), m.of)
        coupled = [
            (c_follower, c.joint, float(c.ratio))
            for c_follower, c in self._mirrored_couplings(
                {
                    f: Coupling(joint=leader, ratio=ratio)
                    for f, leader, ratio in original.spec.coupled
                },
                at.child("of"),
                value=m.of,
            ).items()
        ]
        spec = self._spec(
            name=name,
            joints=tuple(joints),
            objective=objective,
            settings=settings,
            start_from=m.of,
            mirror=True,
            advance=original.spec.planned_advance_m,
            iterations=iterations,
            first_name=m.name,
            at=at,
            coupled=tuple(coupled),
            retry_joints="as_written" if "retries" in stated else "mirrored",
        )
        self._check_coupled_steps(spec.coupled, settings, lambda _: at.child("of"))
        return _Resolved(spec, settings, at)


#: The components of a foot target, as an error names them.
_POSE_COMPONENTS = ("x", "y", "z", "roll", "pitch", "yaw")


def _check_bounds(objective: Objective, advance_m: float, at: _At) -> None:
    """Every target of a transition within what a robot can do (:mod:`proprio.tasks.limits`).

    The values are checked once evaluated (an expression over parameters
    can reach anything); a mirror's are the mirrored transition's, reflected.
    """

    def check(value: float, bound: float, unit: str, what: str, *path: str | int) -> None:
        if not abs(value) <= bound:
            raise at.child(*path).error(
                f"{what} is {value:.6g} {unit}, beyond the {bound:.4g} {unit} a task may ask "
                f"for (proprio.tasks.limits)",
                value,
            )

    for side, pose in objective.feet_targets.items():
        for i, value in enumerate(pose):
            name = f"the {side} foot's {_POSE_COMPONENTS[i]} target"
            if i < 3:
                check(value, MAX_POSITION_M, "m", name, "feet", side, i)
            else:
                check(value, MAX_TARGET_ANGLE_RAD, "rad", name, "feet", side, i)
    if objective.cop_target_m is not None:
        for i, value in enumerate(objective.cop_target_m):
            check(value, MAX_POSITION_M, "m", f"the CoP target's {'xy'[i]}", "cop", i)
    torso = objective.term("torso")
    if torso is not None:
        for i, value in enumerate(torso.target_rad):
            name = f"the torso's {('roll', 'pitch')[i]} target"
            check(value, MAX_TARGET_ANGLE_RAD, "rad", name, "torso", i)
    posture = objective.term("posture")
    if posture is not None:
        for joint, value in posture.targets.items():
            check(value, MAX_JOINT_ANGLE_RAD, "rad", f"the {joint} target", "posture", joint)
    check(advance_m, MAX_ADVANCE_M, "m", "the planned advance", "advance_m")


def _mirror_rule(scope: _Scope) -> MirrorRule:
    fields = dict(scope.mirror)
    if "negate" in fields:
        fields["negate"] = tuple(fields["negate"])
    rule = MirrorRule(**fields)
    if rule.left_prefix == rule.right_prefix and scope.mirror_at is not None:
        raise scope.mirror_at.error("left_prefix and right_prefix must differ", rule.left_prefix)
    return rule


def _check_declared_retries(scope: _Scope, resolver: _Resolver) -> None:
    """The joints of every retry in ``defaults`` and the profiles, where they are written
    (a transition's own retries are checked with it)."""
    for retries, at in scope.declared_retries:
        for i, retry in enumerate(retries):
            if retry.get("joints") is not None:
                resolver._joint_set(retry["joints"], at.child(i, "joints"))


def _check_joint_groups(scope: _Scope, resolver: _Resolver) -> None:
    for joints, at in scope.groups.values():
        seen: set[str] = set()
        for i, joint in enumerate(joints):
            resolver._joint(joint, at.child(i))
            if joint in seen:
                raise at.child(i).error(f"joint {joint!r} is listed twice", joint)
            seen.add(joint)


def _named_start_posture(
    scope: _Scope, postures: Mapping[str, Mapping[str, float]] | None
) -> dict[str, tuple[float, _At]]:
    """The robot posture ``start_posture: NAME`` names, joint -> (angle, where it was named)."""
    if scope.start_posture_name is None:
        return {}
    name, at = scope.start_posture_name
    known = dict(postures or {})
    if name not in known:
        offered = ", ".join(sorted(known)) or "none"
        raise at.error(f"the robot has no posture {name!r} (its postures: {offered})", name)
    return {joint: (float(angle), at) for joint, angle in known[name].items()}


def _check_start_posture(
    scope: _Scope,
    resolver: _Resolver,
    joint_limits: Mapping[str, object] | None,
    postures: Mapping[str, Mapping[str, float]] | None,
) -> dict[str, float]:
    posture: dict[str, float] = {}
    named = _named_start_posture(scope, postures)
    for joint, (angle, at) in {**named, **scope.start_posture}.items():
        resolver._joint(joint, at)
        if joint_limits is not None and joint in joint_limits:
            lo, hi = _joint_limits(joint_limits[joint])
            if not lo - 1e-9 <= angle <= hi + 1e-9:
                raise at.error(
                    f"start posture of {joint} is outside its joint limits "
                    f"[{lo:.4f}, {hi:.4f}] rad",
                    angle,
                )
        posture[joint] = float(angle)
    return posture


def resolve(
    task: LoadedTask | str | Path,
    *,
    measured: Mapping[str, float] | None = None,
    joint_names: Collection[str],
    joint_limits: Mapping[str, object] | None = None,
    rig: RigLayout,
    postures: Mapping[str, Mapping[str, float]] | None = None,
) -> Plan:
    """Turn a loaded task into a numeric :class:`Plan`, checking every value.

    ``measured``: quantity -> value measured at start (``foot_spacing`` and/or
    ``half_foot_spacing``, m; either one gives the other), and
    ``QUANTITY@TRANSITION`` (:func:`measured_key`) -> value measured as that
    transition started, for parameters with ``at:`` (nominal until given);
    None uses each parameter's ``nominal``.  ``joint_names``/``joint_limits`` are what the
    robot reports (limits as ``(lower, upper)`` or JointLimit-like objects;
    None skips the limit checks).  ``rig`` gives the shoe outlines for the
    support-polygon check.  ``postures`` are the robot's named postures (posture
    name -> joint -> rad, what ``start_posture: stand`` names; the driver's
    ``postures()``).  Raises TaskError.
    """
    if not isinstance(task, LoadedTask):
        task = load_task(task)
    scope = _collect(task)
    plan = _build_plan(
        task, scope, _evaluate_parameters(scope, measured), joint_names, joint_limits, rig, postures
    )
    _check_deferred(task, scope, plan, measured, joint_names, joint_limits, rig, postures)
    return plan


def _build_plan(
    task: LoadedTask,
    scope: _Scope,
    values: dict[str, float],
    joint_names: Collection[str],
    joint_limits: Mapping[str, object] | None,
    rig: RigLayout,
    postures: Mapping[str, Mapping[str, float]] | None = None,
) -> Plan:
    rule = _mirror_rule(scope)
    resolver = _Resolver(scope, values, joint_names, rig, rule)
    _check_joint_groups(scope, resolver)
    _check_declared_retries(scope, resolver)
    for name, entry in scope.profiles.items():
        resolver.profile(name, entry.at)
    posture = _check_start_posture(scope, resolver, joint_limits, postures)
    resolver.start_posture = posture
    resolver.run(task, task.model.sequence, ("sequence",), ())
    if not resolver.steps:
        raise task.source.error("the task has no steps (its sequence is empty)", ("sequence",))
    transitions = [s.transition for s in resolver.steps if s.transition is not None]
    return Plan(
        name=task.model.name,
        source=str(task.path),
        steps=tuple(resolver.steps),
        start_posture=posture,
        mirror_rule=rule,
        parameters=values,
        planned_distance_m=float(sum(t.planned_advance_m for t in transitions)),
        description=task.model.description,
        driver_options={d: dict(o) for d, o in scope.driver_options.items()},
        loadcell_averaging=_averaging(scope.sensing),
        measure_at=_deferred(scope),
        start_stance=_start_stance(scope, transitions[0].name if transitions else None),
    )


def _check_deferred(
    task: LoadedTask,
    scope: _Scope,
    plan: Plan,
    measured: Mapping[str, float] | None,
    joint_names: Collection[str],
    joint_limits: Mapping[str, object] | None,
    rig: RigLayout,
    postures: Mapping[str, Mapping[str, float]] | None = None,
) -> None:
    """Every ``at`` names a transition of the plan, and no transition before
    it uses the parameter (it would run with the nominal value).

    The use is found by resolving again with the parameter moved a little:
    any transition before ``at`` whose spec changes depends on it.
    """
    order = [t.name for t in plan.transitions]
    for name, entry in scope.params.items():
        d = entry.definition
        if not isinstance(d, MeasuredParameter) or d.at is None:
            continue
        where = entry.at.child("at")
        if d.at not in order:
            raise where.error(
                f"parameter {name!r} is measured at transition {d.at!r}, which is not in "
                f"the plan{_hint(d.at, order, 'transitions')}",
                d.at,
            )
        delta = 1e-6 * max(1.0, abs(plan.parameters[name]))
        moved = _build_plan(
            task,
            scope,
            _evaluate_parameters(scope, measured, {name: delta}),
            joint_names,
            joint_limits,
            rig,
            postures,
        )
        for before, after in zip(plan.transitions, moved.transitions, strict=True):
            if before.name == d.at:
                break
            if before != after:
                raise where.error(
                    f"parameter {name!r} is measured when {d.at!r} starts, but the earlier "
                    f"transition {before.name!r} uses it (it would run with the nominal "
                    f"value); give that transition its own parameter",
                    d.at,
                )


def validate_file(
    path: str | Path,
    *,
    joint_names: Collection[str],
    rig: RigLayout,
    joint_limits: Mapping[str, object] | None = None,
    postures: Mapping[str, Mapping[str, float]] | None = None,
) -> Plan:
    """Load and resolve with nominal measured values: what ``proprio validate`` runs."""
    return resolve(
        load_task(path),
        measured=None,
        joint_names=joint_names,
        joint_limits=joint_limits,
        rig=rig,
        postures=postures,
    )
