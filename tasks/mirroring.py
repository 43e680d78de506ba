"""Left/right mirroring of joint names, postures and objectives.

The paper drives the second leg with "the stored configuration trajectories,
mirrored" (the seed paper, Sec. II-A).  Mirroring is pure bookkeeping on names and
signs, given a :class:`proprio.tasks.plan.MirrorRule`:

- a joint ``L<X>`` becomes ``R<X>`` and back; joints with neither prefix
  (``HeadYaw``) keep their name;
- in a posture, joints whose suffix is in ``rule.negate`` (roll and yaw
  joints) change sign;
- a CoP target (floating-base coordinates, y to the left) has its y
  negated, and a foot target its y, roll and yaw (x, z and pitch are
  unchanged by a reflection in the sagittal plane).

How a whole objective mirrors is each cost term's own rule
(:func:`proprio.tasks.terms.mirror_objective`).  The loader uses this for
``mirror`` items, the behaviours to replay a stored solution and its model
on the other side.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from proprio.contracts import Side
from proprio.tasks.plan import MirrorRule

__all__ = [
    "mirror_cop",
    "mirror_foot_target",
    "mirror_joint_name",
    "mirror_joints",
    "mirror_posture",
    "mirror_side",
    "mirror_sign",
    "other_side",
]


def mirror_side(side: Side) -> Side:
    """``"left"`` <-> ``"right"``."""
    return "right" if side == "left" else "left"


#: The other foot (the same as :func:`mirror_side`).
other_side = mirror_side


def _neg(value: float) -> float:
    """-value, but 0.0 stays 0.0 (not -0.0), so mirrored plans print cleanly."""
    return 0.0 - value


def _split(name: str, rule: MirrorRule) -> tuple[str | None, str]:
    """(side prefix or None, suffix X)."""
    if rule.left_prefix and name.startswith(rule.left_prefix):
        return rule.left_prefix, name[len(rule.left_prefix) :]
    if rule.right_prefix and name.startswith(rule.right_prefix):
        return rule.right_prefix, name[len(rule.right_prefix) :]
    return None, name


def mirror_joint_name(name: str, rule: MirrorRule) -> str:
    """``LHipRoll`` <-> ``RHipRoll``; an unsided name (``HeadYaw``) maps to itself."""
    prefix, suffix = _split(name, rule)
    if prefix is None:
        return name
    other = rule.right_prefix if prefix == rule.left_prefix else rule.left_prefix
    return other + suffix


def mirror_joints(names: Sequence[str], rule: MirrorRule) -> tuple[str, ...]:
    """Mirror every name, keeping the order."""
    return tuple(mirror_joint_name(n, rule) for n in names)


def mirror_sign(name: str, rule: MirrorRule) -> float:
    """-1.0 when mirroring negates joint ``name``'s angle (roll, yaw), else 1.0.

    The suffix X decides (the whole name for an unsided joint).
    """
    return -1.0 if _split(name, rule)[1] in rule.negate else 1.0


def mirror_posture(posture: Mapping[str, float], rule: MirrorRule) -> dict[str, float]:
    """The posture of the other side: names swapped, roll/yaw joints negated.

    Raises ValueError when two joints mirror onto the same name (a rule whose
    prefixes do not separate the sides).
    """
    out: dict[str, float] = {}
    for name, angle in posture.items():
        target = mirror_joint_name(name, rule)
        if target in out:
            raise ValueError(f"mirror rule maps two joints onto {target!r}")
        negate = _split(name, rule)[1] in rule.negate
        out[target] = _neg(float(angle)) if negate else float(angle)
    return out


def mirror_cop(cop: tuple[float, float]) -> tuple[float, float]:
    return (cop[0], _neg(cop[1]))


def mirror_foot_target(
    target: tuple[float, float, float, float, float, float],
) -> tuple[float, float, float, float, float, float]:
    """[x, y, z, roll, pitch, yaw] -> [x, -y, z, -roll, pitch, -yaw]."""
    x, y, z, roll, pitch, yaw = target
    return (x, _neg(y), z, _neg(roll), pitch, _neg(yaw))
