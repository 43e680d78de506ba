"""The cost terms, in residual order: the registry.

:data:`TERMS` lists every term of the cost (:class:`~proprio.tasks.terms.base.Term`):
the core terms of Eq. 1 (the CoP, the foot poses) and the plug-ins (the load
share, the torso tilt, the posture, the shoe clearance).  Its order is the
order of the residual rows, of the schema's keys and of the loader's checks.
A new term is one module here and one entry in :data:`TERMS`.

The functions below answer questions about a whole objective by asking each
of its terms: the layout of its residual (:func:`residual_layout`), the row a
mirrored model reads (:func:`source_row`), the objective for the other side
(:func:`mirror_objective`) and what a measurement must carry for it
(:func:`readings`).
"""

from __future__ import annotations

from proprio.tasks.mirroring import other_side
from proprio.tasks.plan import MirrorRule, Objective
from proprio.tasks.terms.base import (
    CostUndefinedError,
    ResolveContext,
    Row,
    Term,
    TermPlot,
    wrap_angle,
)
from proprio.tasks.terms.clearance import CLEARANCE, ClearanceSpec
from proprio.tasks.terms.cop import COP, CopSpec
from proprio.tasks.terms.feet import FEET, FeetSpec
from proprio.tasks.terms.load import LOAD, LoadSpec
from proprio.tasks.terms.posture import POSTURE, PostureSpec
from proprio.tasks.terms.torso import TORSO, TorsoSpec

__all__ = [
    "TERMS",
    "ClearanceSpec",
    "CopSpec",
    "CostUndefinedError",
    "FeetSpec",
    "LoadSpec",
    "PostureSpec",
    "ResolveContext",
    "Row",
    "Term",
    "TermPlot",
    "TorsoSpec",
    "mirror_objective",
    "readings",
    "residual_layout",
    "source_row",
    "term",
    "terms_of",
    "wrap_angle",
]

#: Every cost term, in residual order.
TERMS: tuple[Term, ...] = (COP, FEET, LOAD, TORSO, POSTURE, CLEARANCE)


def term(name: str) -> Term:
    """The registered term called ``name`` (KeyError when there is none)."""
    for t in TERMS:
        if t.name == name:
            return t
    raise KeyError(f"no cost term {name!r}; terms: {', '.join(t.name for t in TERMS)}")


def terms_of(objective: Objective) -> list[tuple[Term, object]]:
    """(term, spec) of each term ``objective`` has, in residual order."""
    return [(t, objective.terms[t.name]) for t in TERMS if t.name in objective.terms]


def residual_layout(objective: Objective) -> list[Row]:
    """``(key, component, sqrt weight)`` of each row of ``objective``'s residual.

    ``key`` is "cop" (components x, y), a foot side (x, y, z, roll, pitch,
    yaw), "load:<side>", "torso" (roll, pitch), "posture:<joint>" or
    "clearance" (component 0 for the one-row parts).
    """
    out: list[Row] = []
    for t, spec in terms_of(objective):
        out += t.rows(spec)
    return out


def source_row(key: str, component: int, *, mirror: bool, rule: MirrorRule) -> tuple[str, float]:
    """(key, sign) of the source row that row ``(key, component)`` of a warm-started
    objective reads: itself (sign 1) unless ``mirror``, else its mirror image."""
    if not mirror:
        return key, 1.0
    for t in TERMS:
        if t.owns(key):
            return t.source_row(key, component, rule)
    raise KeyError(f"no cost term has residual rows {key!r}")


def mirror_objective(objective: Objective, rule: MirrorRule | None = None) -> Objective:
    """The same objective for the other side, in the other foot's floating base."""
    rule = rule or MirrorRule()
    return Objective(
        base_side=other_side(objective.base_side),
        terms={t.name: t.mirror(spec, rule) for t, spec in terms_of(objective)},
    )


def readings(objective: Objective) -> frozenset[str]:
    """The measurement fields ``objective``'s terms read beyond the sensor's own."""
    out: frozenset[str] = frozenset()
    for t, _ in terms_of(objective):
        out |= t.reads
    return out
