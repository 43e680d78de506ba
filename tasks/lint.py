"""Warnings for task authors: settings that validate but are known to go wrong.

``proprio validate`` runs :func:`lint` on every file it resolves; each
:class:`LintWarning` names the file, the line and the transition, says what
goes wrong and what to write instead.  Nothing here refuses a task: the
checks are about how a search behaves on a robot, which the format cannot
decide.

The checks read the resolved :class:`~proprio.tasks.plan.Plan` (which joints
a transition searches, what its objective targets), and the loaded task file
only to find where each transition is written.  Joints are told apart by the
names task files use: the mirror rule's side prefixes (``L``/``R``) and the
suffixes in :data:`ROLL_SUFFIXES` and :data:`PITCH_SUFFIXES`.

- **Free rolls in double support** (``closed-chain``): a transition with
  both feet targeted on the floor and both loaded that searches roll joints
  of both legs, each on its own.  The legs and the floor form a closed
  chain; a probe of one roll joint alone strains it until the lighter shoe
  slips (in simulation, the mirrored return of a sway written so slid a
  shoe by two centimetres).  Searching one roll joint with the others
  ``coupled`` to it moves the chain without strain.  A plan of that one
  transition alone is not warned: searched from the standing start, as the
  paper's a -> b (``tasks/shift_cop.yaml``), it meets its goals with the
  shoes in place; in a sequence the searches start from shifted stances.
- **Drift under a mirror** (``drift``): a mirrored transition whose searched
  pitch joints leave a sagittal direction that no goal holds (typically
  the body's height: with both feet held, six pitch joints have three
  directions, and a CoP x target and a torso pitch pin two of them).  Each
  copy ends somewhere else along it, and the copies compound: the legs
  straighten or crouch step by step.  A ``posture`` term on the support
  knee holds it.
- **A searched direction with no goal** (``no-goal``): pitch joints
  searched and nothing in x, z or pitch targeted, or roll joints searched
  and nothing in y, z or roll: the search moves those joints for no
  measured reason, and only the step bound limits where they go.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from proprio.contracts import SIDES, Side
from proprio.tasks.loader import CONTACT_Z_TOLERANCE_M, LoadedTask
from proprio.tasks.mirroring import other_side
from proprio.tasks.plan import MirrorRule, Objective, Plan, TransitionSpec
from proprio.tasks.source import PathKey
from proprio.wording import counted

__all__ = [
    "PITCH_SUFFIXES",
    "ROLL_SUFFIXES",
    "UNLOADED_SHARE",
    "LintWarning",
    "lint",
]

#: Joint-name suffixes (after the side prefix) of the leg joints that roll the
#: legs sideways, and of those that pitch them forward and back.
ROLL_SUFFIXES: tuple[str, ...] = ("HipRoll", "AnkleRoll")
PITCH_SUFFIXES: tuple[str, ...] = ("HipPitch", "KneePitch", "AnklePitch")
#: A foot whose load target is at most this share of the weight is being freed,
#: not held: it is no part of the closed chain.
UNLOADED_SHARE = 0.1
#: Knee joint suffix, for the suggested posture term.
_KNEE = "KneePitch"


@dataclass(frozen=True)
class LintWarning:
    """One warning: where (file, line, transition), which check, and what to do."""

    file: Path
    line: int | None
    transition: str
    check: str
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line is not None else str(self.file)
        return f"{where}: {self.transition}: {self.message} [{self.check}]"


@dataclass(frozen=True)
class _Place:
    file: Path
    line: int | None
    kind: str  # "transition" | "mirror"
    of: str | None = None  # a mirror's source


def lint(task: LoadedTask, plan: Plan) -> list[LintWarning]:
    """The warnings for ``task`` resolved as ``plan``, in plan order, one per
    written transition and check (a repeated transition is warned once)."""
    places = dict(_places(task))
    transitions = plan.transitions
    alone = len(transitions) == 1
    out: list[LintWarning] = []
    seen: set[tuple[str, str]] = set()  # (written transition, message)
    raised: dict[str, set[str]] = {}  # written transition -> the checks it raised
    for spec in transitions:
        motion = spec.name.split("@")[0]
        place = places.get(motion)
        found = _closed_chain(spec, plan.mirror_rule, alone=alone)
        found += _no_goal(spec, plan.mirror_rule)
        if place is not None and place.kind == "mirror":
            # the mirror copies its source's joints and goals: what the source is
            # warned about is fixed there, and not said twice
            inherited = raised.get((place.of or "").split("@")[0], set())
            found = [(c, m) for c, m in found if c not in inherited]
            found += _drift(spec, place, plan)
        raised.setdefault(motion, set()).update(check for check, _ in found)
        for check, message in found:
            if (motion, message) in seen:
                continue
            seen.add((motion, message))
            file = place.file if place else task.path
            line = place.line if place else None
            out.append(LintWarning(file, line, motion, check, message))
    return out


# ------------------------------------------------------------------ where things are


def _places(task: LoadedTask) -> Iterator[tuple[str, _Place]]:
    """Each transition and mirror item written in ``task`` (and its includes)."""
    yield from _items(task, task.model.sequence, ("sequence",))


def _items(
    task: LoadedTask, items: Sequence[object], base: PathKey
) -> Iterator[tuple[str, _Place]]:
    for i, item in enumerate(items):
        path = base + (i,)
        transition = getattr(item, "transition", None)
        mirror = getattr(item, "mirror", None)
        repeat = getattr(item, "repeat", None)
        if transition is not None:
            yield (
                transition.name,
                _Place(task.path, _line(task, path + ("transition",)), "transition"),
            )
        elif mirror is not None:
            yield (
                mirror.name,
                _Place(task.path, _line(task, path + ("mirror",)), "mirror", mirror.of),
            )
        elif repeat is not None:
            yield from _items(task, repeat.sequence, path + ("repeat", "sequence"))
        elif path in task.includes:
            yield from _places(task.includes[path])


def _line(task: LoadedTask, path: PathKey) -> int | None:
    mark = task.source.locate(path)
    return None if mark is None else mark[0]


# ------------------------------------------------------------------ joints and goals


def _split(joint: str, rule: MirrorRule) -> tuple[Side | None, str]:
    """The side of a joint by the mirror rule's prefixes, and the rest of its name."""
    if joint.startswith(rule.left_prefix):
        return "left", joint[len(rule.left_prefix) :]
    if joint.startswith(rule.right_prefix):
        return "right", joint[len(rule.right_prefix) :]
    return None, joint


def _is(joint: str, rule: MirrorRule, suffixes: tuple[str, ...]) -> bool:
    return _split(joint, rule)[1] in suffixes


def _inputs(spec: TransitionSpec, rule: MirrorRule, suffixes: tuple[str, ...]) -> list[str]:
    """The searched joints that move a joint of this kind: it, or a follower of it."""
    return [
        j
        for j in spec.joints
        if _is(j, rule, suffixes)
        or any(
            leader == j and ratio and _is(f, rule, suffixes) for f, leader, ratio in spec.coupled
        )
    ]


# The objective's goals are read by the five functions below and nowhere else:
# each returns a term's targets and weights, or None where the objective lacks it.


def _cop_goal(o: Objective) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The CoP target [x, y] and its weights."""
    cop = o.term("cop")
    return None if cop is None else (cop.target_m, cop.weight)


def _feet_goal(o: Objective) -> tuple[Mapping[Side, Sequence[float]], Sequence[float]]:
    """Each targeted foot's [x, y, z, roll, pitch, yaw] and the six weights."""
    feet = o.term("feet")
    return ({}, (0.0,) * 6) if feet is None else (feet.targets, feet.weight)


def _torso_weights(o: Objective) -> tuple[float, float] | None:
    """The torso term's [roll, pitch] weights."""
    torso = o.term("torso")
    return None if torso is None else torso.weight


def _load_goal(o: Objective) -> tuple[Mapping[Side, float], float] | None:
    """Each targeted shoe's share of the weight, and the term's weight."""
    load = o.term("load")
    return None if load is None or not load.targets else (load.targets, load.weight)


def _posture_goal(o: Objective) -> tuple[Mapping[str, float], float] | None:
    """The joint angles to stay near, and the term's weight."""
    posture = o.term("posture")
    return None if posture is None or not posture.targets else (posture.targets, posture.weight)


def _free_foot(spec: TransitionSpec) -> tuple[Sequence[float], Sequence[float]] | None:
    """The targeted pose of the foot that is not the base, and the foot weights."""
    targets, weights = _feet_goal(spec.objective)
    target = targets.get(other_side(spec.objective.base_side))
    return None if target is None else (target, weights)


@dataclass(frozen=True)
class _Plane:
    """What moves in one plane: the joints, and the goals' components in it."""

    joints: tuple[str, ...]
    cop: int  # CoP component
    foot: tuple[int, ...]  # foot pose components
    torso: int  # torso tilt component
    load: bool  # whether the load split is a goal in this plane


#: The sagittal chain (pitch joints: x, z, pitch) and the frontal one (roll
#: joints: y, z, roll, and the split of the weight between the shoes).
_SAGITTAL = _Plane(PITCH_SUFFIXES, cop=0, foot=(0, 2, 4), torso=1, load=False)
_FRONTAL = _Plane(ROLL_SUFFIXES, cop=1, foot=(1, 2, 3), torso=0, load=True)


def _goals(spec: TransitionSpec, rule: MirrorRule, plane: _Plane, *, floor_holds: bool) -> int:
    """How many goals pin a direction of one plane's chain.

    ``floor_holds``: an untargeted free foot counts as held where it stands.
    """
    o = spec.objective
    cop, foot = _cop_goal(o), _free_foot(spec)
    goals = int(cop is not None and cop[1][plane.cop] > 0)
    if foot is not None:
        goals += sum(1 for k in plane.foot if foot[1][k] > 0)
    elif floor_holds:
        goals += len(plane.foot)
    torso = _torso_weights(o)
    goals += int(torso is not None and torso[plane.torso] > 0)
    load = _load_goal(o)
    # a ceiling on a share (``at_most``) bounds the split without pinning it
    goals += int(plane.load and load is not None and load[1] > 0 and not o.term("load").at_most)
    posture = _posture_goal(o)
    if posture is not None and posture[1] > 0:
        goals += sum(1 for j in posture[0] if _is(j, rule, plane.joints))
    return goals


def _loaded_on_floor(spec: TransitionSpec) -> bool:
    """Both feet targeted on the floor, and neither being unloaded."""
    targets, _ = _feet_goal(spec.objective)
    on_floor = all(
        side in targets and abs(targets[side][2]) <= CONTACT_Z_TOLERANCE_M for side in SIDES
    )
    load = _load_goal(spec.objective)
    freed = load is not None and any(share <= UNLOADED_SHARE for share in load[0].values())
    return on_floor and not freed


# ------------------------------------------------------------------------ the checks


def _closed_chain(spec: TransitionSpec, rule: MirrorRule, *, alone: bool) -> list[tuple[str, str]]:
    if alone or not _loaded_on_floor(spec):
        return []
    free = [j for j in spec.joints if _is(j, rule, ROLL_SUFFIXES)]
    if {_split(j, rule)[0] for j in free} != set(SIDES):
        return []
    leader = free[0]
    kind = _split(leader, rule)[1]
    followers = ", ".join(
        f"{j}: {{joint: {leader}, ratio: {1 if _split(j, rule)[1] == kind else -1}}}"
        for j in free[1:]
    )
    return [
        (
            "closed-chain",
            f"searches the roll joints of both legs on their own ({', '.join(free)}) with both "
            "feet loaded on the floor: the legs form a closed chain, and a probe of one roll "
            "joint alone strains it until the lighter shoe slips off its place; "
            f"search {leader} alone and couple the others to it, as the "
            f"sway of tasks/walk.yaml does: joints: [{leader}], coupled: {{{followers}}}",
        )
    ]


def _drift(spec: TransitionSpec, place: _Place, plan: Plan) -> list[tuple[str, str]]:
    rule = plan.mirror_rule
    pitch = _inputs(spec, rule, PITCH_SUFFIXES)
    free = len(pitch) - _goals(spec, rule, _SAGITTAL, floor_holds=True)
    if free <= 0:
        return []
    source = place.of or "its source"
    source_spec = next((t for t in plan.transitions if t.name == source), None)
    base = source_spec.objective.base_side if source_spec else other_side(spec.objective.base_side)
    prefix = rule.left_prefix if base == "left" else rule.right_prefix
    knee = f"{prefix}{_KNEE}"
    # The list form keeps the knee near its start-posture angle, as the shipped walks do.
    example = f"posture: [{knee}]"
    return [
        (
            "drift",
            f"mirrors {source}, whose {len(pitch)} searched pitch joints leave "
            f"{counted(free, 'direction')} that no goal holds (with both feet held, "
            "typically the body's height): each copy ends elsewhere along it and the copies "
            f"add up, the legs straightening or crouching step by step; give {source} a "
            f"`posture` term on its support knee (e.g. {example}, weights: {{posture: 10.0}}), "
            "which the mirror takes over",
        )
    ]


def _no_goal(spec: TransitionSpec, rule: MirrorRule) -> list[tuple[str, str]]:
    out = []
    pitch = _inputs(spec, rule, PITCH_SUFFIXES)
    if pitch and _goals(spec, rule, _SAGITTAL, floor_holds=False) == 0:
        out.append(
            (
                "no-goal",
                f"searches pitch joints ({', '.join(pitch)}) but targets nothing they move: no "
                "CoP x, no x, z or pitch of the free foot, no torso pitch, no posture of a pitch "
                "joint; the search moves them for no measured reason: give a goal in x or z, or "
                "leave them out of joints",
            )
        )
    roll = _inputs(spec, rule, ROLL_SUFFIXES)
    if roll and _goals(spec, rule, _FRONTAL, floor_holds=False) == 0:
        out.append(
            (
                "no-goal",
                f"searches roll joints ({', '.join(roll)}) but targets nothing they move: no "
                "CoP y, no y, z or roll of the free foot, no load share, no torso roll, no "
                "posture of a roll joint; give a goal in y, or leave them out of joints",
            )
        )
    return out
