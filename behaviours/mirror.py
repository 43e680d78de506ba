"""Left/right mirroring of postures ("the other leg mirrors the stored trajectory").

With a :class:`proprio.tasks.plan.MirrorRule`, a joint ``left_prefix + X`` becomes
``right_prefix + X`` and back; a joint without a side prefix (``HeadYaw``)
keeps its name.  Values change sign when the suffix X (the whole name for an
unprefixed joint) is in ``rule.negate``: roll and yaw joints turn the other
way on the other side, pitch joints do not.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from proprio.contracts import Side
from proprio.tasks.plan import MirrorRule

__all__ = ["mirror_joint_name", "mirror_joints", "mirror_posture", "mirror_side", "mirror_sign"]


def _split(name: str, rule: MirrorRule) -> tuple[str | None, str]:
    """(side prefix or None, suffix X)."""
    if rule.left_prefix and name.startswith(rule.left_prefix):
        return rule.left_prefix, name[len(rule.left_prefix) :]
    if rule.right_prefix and name.startswith(rule.right_prefix):
        return rule.right_prefix, name[len(rule.right_prefix) :]
    return None, name


def mirror_joint_name(name: str, rule: MirrorRule) -> str:
    """``LHipRoll`` -> ``RHipRoll`` (and back); unprefixed names unchanged."""
    prefix, suffix = _split(name, rule)
    if prefix is None:
        return name
    other = rule.right_prefix if prefix == rule.left_prefix else rule.left_prefix
    return other + suffix


def mirror_joints(names: Sequence[str], rule: MirrorRule) -> tuple[str, ...]:
    """Mirror every name, keeping the order."""
    return tuple(mirror_joint_name(n, rule) for n in names)


def mirror_sign(name: str, rule: MirrorRule) -> float:
    """-1.0 when mirroring negates joint ``name``'s angle (roll, yaw), else 1.0."""
    return -1.0 if _split(name, rule)[1] in rule.negate else 1.0


def mirror_posture(posture: Mapping[str, float], rule: MirrorRule) -> dict[str, float]:
    """The posture of the other side: names swapped, roll/yaw values negated.

    Raises ValueError when two joints mirror onto the same name (a rule whose
    prefixes do not separate the sides).
    """
    out: dict[str, float] = {}
    for name, q in posture.items():
        target = mirror_joint_name(name, rule)
        if target in out:
            raise ValueError(f"mirror rule maps two joints onto {target!r}")
        out[target] = mirror_sign(name, rule) * float(q)
    return out


def mirror_side(side: Side) -> Side:
    """``"left"`` <-> ``"right"``."""
    return "right" if side == "left" else "left"
