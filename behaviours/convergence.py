"""CheckConvergence: the stopping rules of a transition.

In order: f(q_k) < ``cost_threshold`` ("cost_threshold"); the last base
point meets every ``tolerance`` of the spec ("within_tolerance": the CoP,
foot and load-share errors in their own units); two consecutive base costs
differ by less than ``min_improvement``, or by less than the fraction
``min_relative_improvement`` of the cost ("min_improvement", the rule that
ends objectives the joints cannot reach exactly); ``max_updates`` updates
done ("max_updates", the guard that keeps a search from looping forever).
All but the last count as converged.

Why tolerances beside the cost threshold: the cost also carries terms that
only steer (the torso tilt, the posture of redundant joints), so a posture
that meets every goal can still cost more than the threshold.  In the
simulated walk a replayed slide began 1.6 mm off in the CoP and 1.8 mm in
the foot, and then spent 110 searches lowering the torso and posture terms.

The improvement rule waits one update when the optimizer asks for it
(``recheck`` in the search state): a trust-region step from a model measured
elsewhere (or before a foot changed contact) that gained little says more
about the model than about the robot, so fresh probes decide.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import py_trees
from py_trees.common import Status

from proprio.behaviours.blackboard import KEY_SEARCH, SearchState, attach_client
from proprio.behaviours.cost import CostBreakdown, CostUndefinedError, evaluate
from proprio.tasks.plan import ConvergenceSpec, ToleranceSpec

__all__ = [
    "CONVERGED_REASONS",
    "REASON_COST_THRESHOLD",
    "REASON_MAX_UPDATES",
    "REASON_MIN_IMPROVEMENT",
    "REASON_WITHIN_TOLERANCE",
    "CheckConvergence",
    "ConvergenceReason",
    "convergence_reason",
    "improvement_threshold",
    "within_tolerance",
]

ConvergenceReason = Literal["cost_threshold", "within_tolerance", "min_improvement", "max_updates"]
REASON_COST_THRESHOLD: ConvergenceReason = "cost_threshold"
REASON_WITHIN_TOLERANCE: ConvergenceReason = "within_tolerance"
REASON_MIN_IMPROVEMENT: ConvergenceReason = "min_improvement"
REASON_MAX_UPDATES: ConvergenceReason = "max_updates"
#: Reasons that mean the method stopped normally (not on the update budget).
CONVERGED_REASONS: frozenset[str] = frozenset(
    {REASON_COST_THRESHOLD, REASON_WITHIN_TOLERANCE, REASON_MIN_IMPROVEMENT}
)


def within_tolerance(breakdown: CostBreakdown, tolerance: ToleranceSpec | None) -> bool:
    """True when every tolerance that applies holds (and at least one applies).

    A tolerance applies when it is given and the objective has that term.
    """
    checks: list[bool] = []
    if tolerance is None:
        return False
    cop, foot = breakdown.cop_error_mm, breakdown.foot_error_mm
    if tolerance.cop_mm is not None and cop is not None:
        checks.append(cop <= tolerance.cop_mm)
    if tolerance.foot_mm is not None and foot is not None:
        checks.append(foot <= tolerance.foot_mm)
    if tolerance.load is not None and breakdown.load_errors:
        checks.append(all(abs(e) <= tolerance.load for e in breakdown.load_errors.values()))
    return bool(checks) and all(checks)


def improvement_threshold(cost: float, spec: ConvergenceSpec) -> float:
    """The change of f below which the improvement rule stops a search at cost ``cost``.

    max(``min_improvement``, ``min_relative_improvement`` * |f|): the absolute
    form ends searches near their goal; the relative one (scipy's ``ftol``)
    ends those stuck far from it, where the measurement noise moves a large
    cost by more than any absolute threshold that suits small costs, so the
    absolute rule alone let them run to ``max_updates``.
    """
    return max(spec.min_improvement, spec.min_relative_improvement * abs(cost))


def convergence_reason(
    history: Sequence[float],
    updates: int,
    spec: ConvergenceSpec,
    *,
    recheck: bool = False,
    goals_met: bool = False,
) -> ConvergenceReason | None:
    """Which stopping rule holds for base costs ``history`` after ``updates``, or None.

    ``recheck``: skip the improvement rule this time (see the module docstring).
    ``goals_met``: the last base point is :func:`within_tolerance`.
    """
    if history and history[-1] < spec.cost_threshold:
        return REASON_COST_THRESHOLD
    if goals_met:
        return REASON_WITHIN_TOLERANCE
    if (
        not recheck
        and len(history) >= 2
        and abs(history[-1] - history[-2]) < improvement_threshold(history[-1], spec)
    ):
        return REASON_MIN_IMPROVEMENT
    if updates >= spec.max_updates:
        return REASON_MAX_UPDATES
    return None


class CheckConvergence(py_trees.behaviour.Behaviour):
    """SUCCESS when a stopping rule holds (and records which), else FAILURE.

    It sits first in a ``Selector(memory=False)`` and is re-ticked every
    tick; its inputs (history, updates, the base measurement) only change
    when an update ends, so it fails throughout an update and decides right
    after one.  The tolerance check evaluates the base measurement once, not
    on every tick of the update that follows it.

    Lifecycle:

    - ``setup()``: nothing.
    - ``initialise()``: nothing.
    - ``update()``: one tick; writes ``converged`` and ``reason`` to
      ``/proprio/search`` when a rule holds.
    - ``terminate()``: nothing.
    """

    def __init__(self, name: str = "Converged?"):
        super().__init__(name=name)
        self.blackboard = attach_client(self, write=(KEY_SEARCH,))
        #: (base measurement, its tolerance verdict) of the last check
        self._checked: tuple[object, bool] | None = None

    def update(self) -> Status:
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        reason = convergence_reason(
            state.history,
            state.updates,
            state.spec.convergence,
            recheck=state.recheck,
            goals_met=self._goals_met(state),
        )
        if reason is None:
            f = state.history[-1] if state.history else float("nan")
            self.feedback_message = f"not yet: f = {f:.6g} after {state.updates} update(s)"
            return Status.FAILURE
        state.reason = reason
        state.converged = reason in CONVERGED_REASONS
        self.blackboard.set(KEY_SEARCH, state, overwrite=True)
        self.feedback_message = f"{reason} after {state.updates} update(s)"
        return Status.SUCCESS

    def _goals_met(self, state: SearchState) -> bool:
        tolerance = state.spec.convergence.tolerance
        measurement = state.base_measurement
        if tolerance is None or measurement is None:
            return False
        if self._checked is not None and self._checked[0] is measurement:
            return self._checked[1]
        try:
            met = within_tolerance(evaluate(measurement, state.spec.objective), tolerance)
        except CostUndefinedError:
            met = False
        self._checked = (measurement, met)
        return met
