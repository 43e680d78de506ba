"""Goals: what a transition must reach, judged apart from what stopped its search.

A stopping rule (:mod:`proprio.behaviours.convergence`) says when a search
ends; a goal says whether it succeeded.  A search that stopped on
``min_improvement`` 10 mm off its foot target stopped normally and still
missed.  The goals of a transition (:class:`~proprio.tasks.plan.GoalSpec`)
are checked on its last base point, each in its own unit:

- CoP: |C - C_d| <= ``cop_mm`` (where the objective has a CoP term);
- feet: max_j |p_j - p_d,j| <= ``foot_mm`` over the targeted feet (x, y, z);
- load: |share_j - target_j| <= ``load`` for every shoe with a load target.

A transition without a base measurement (it never measured) meets nothing.
"""

from __future__ import annotations

from proprio.behaviours.cost import CostBreakdown
from proprio.tasks.plan import GoalSpec

__all__ = ["goal_misses", "misses_text"]


def goal_misses(breakdown: CostBreakdown | None, goals: GoalSpec) -> tuple[str, ...]:
    """The goals ``breakdown`` misses, as short phrases ("foot 8.1 mm > 5"); () when all are met."""
    if breakdown is None:
        return ("not measured",)
    misses: list[str] = []
    cop = breakdown.cop_error_mm
    if cop is not None and not cop <= goals.cop_mm:
        misses.append(f"CoP {cop:.1f} mm > {goals.cop_mm:g}")
    foot = breakdown.foot_error_mm
    if foot is not None and not foot <= goals.foot_mm:
        misses.append(f"foot {foot:.1f} mm > {goals.foot_mm:g}")
    for side, error in sorted(breakdown.load_errors.items()):
        if not abs(error) <= goals.load:
            misses.append(f"{side} load share off by {abs(error):.2f} > {goals.load:g}")
    return tuple(misses)


def misses_text(misses: tuple[str, ...]) -> str:
    """ "met", or "MISSED (CoP 7.4 mm > 5, foot 7.3 mm > 5)"."""
    return "met" if not misses else f"MISSED ({', '.join(misses)})"
