"""Attempts at a transition: recovery from a missed goal as fallbacks in the tree.

A transition is a Selector of attempts; each attempt is a Sequence that ends
in a goals check, so an attempt that misses its goals *fails* and the
selector goes on to the next one, the retries the task file declares
(``retries:``)::

    Sequence "<name>" (memory=True)
      Selector "attempts of <name>" (memory=True)
        Sequence "attempt 1/N" (memory=True)
          SetObjective <name>
          [Entry within E mm?]                  max_entry_error_mm
          [ReplayStored ...]                    a warm start
          Measure f(q0)
          [EstimateNoise]
          [Free foot unloaded?]                 guards.start_free_load_max
          Selector "until converged" ...
          Goals met?
        Sequence "attempt 2/N (<label>)" (memory=True)
          Retry?                                no fault, and a miss a retry may repair
          [Back to the entry of <name>]         restart: entry
          Restart <name> (<label>)              a fresh, cold search: the retry's settings
          Measure f(q0)
          ...
          Goals met?
        ...
        After a miss: <on_miss>                 every attempt missed: keep the last one
      StoreSolution <name>
      [Stop if missed]                          on_miss: stop

Why a fault does not become a retry: every leaf that fails for a fault (a
fall, a refused target, the sensors) writes ``/proprio/abort``; the leaves
that end an attempt for a miss (Goals met?, the guards) do not, they record
an :class:`~proprio.behaviours.blackboard.AttemptRecord` instead.  ``Retry?``
heads every retry and "After a miss" checks the same, so a fault fails the
selector, hence the run.

A retry searches cold: Restart writes a fresh
:class:`~proprio.behaviours.blackboard.SearchState` (so the optimizers start
with fresh memory: new probes, no inherited model) for the spec the retry
makes of the transition's (:meth:`proprio.tasks.plan.RetrySpec.apply`); the
searches count on, and the trajectory the transition stores is continuous:
a retry from ``here`` keeps the path so far in its ``replayed``, a retry
from the ``entry`` starts the path anew where the transition began.

All the attempts share one list of records (``SearchState.attempts``): the
result of the transition (:func:`proprio.behaviours.solution.summarise`)
reports each.  The store keeps the posture of the attempt that met, or of
the last one (the robot stands there).  With ``on_miss: stop`` the missed
transition is stored too, and the run then stops with abort kind
``goals_missed``; ``--resume`` searches that transition again
(:func:`proprio.behaviours.builder.resume_skip`).
"""

from __future__ import annotations

import math
from typing import Any

import py_trees
from py_trees.common import Status

from proprio.behaviours.blackboard import (
    ABORT_GOALS_MISSED,
    KEY_ABORT,
    KEY_COMMANDED,
    KEY_REPLANNED,
    KEY_SEARCH,
    AttemptRecord,
    SearchState,
    attach_client,
    read_optional,
    write_abort,
)
from proprio.behaviours.collaborators import require
from proprio.behaviours.cost import CostBreakdown, CostUndefinedError, evaluate
from proprio.behaviours.goals import goal_misses
from proprio.behaviours.motion import WaypointMove
from proprio.behaviours.safety import clamp_to_limits
from proprio.contracts import Driver, Side
from proprio.tasks.plan import OnMiss, RetrySpec, TransitionSpec
from proprio.wording import counted

__all__ = [
    "AcceptMiss",
    "GoalsMet",
    "MoveToEntry",
    "RestartSearch",
    "RetryAllowed",
    "StopIfMissed",
    "end_attempt",
    "entry_waypoints",
]


def _breakdown(state: SearchState) -> CostBreakdown | None:
    if state.base_measurement is None:
        return None
    try:
        return evaluate(state.base_measurement, state.spec.objective)
    except CostUndefinedError:
        return None


def end_attempt(
    client: py_trees.blackboard.Client,
    state: SearchState,
    reason: str,
    misses: tuple[str, ...] | None = None,
    *,
    retryable: bool = True,
) -> AttemptRecord:
    """Record how the current attempt ended (appended to ``state.attempts``).

    ``misses``: what it missed; None judges the last base point against the
    transition's goals (:func:`proprio.behaviours.goals.goal_misses`).  The
    client needs write access to ``/proprio/search``.
    """
    b = _breakdown(state)
    if misses is None:
        misses = goal_misses(b, state.spec.goals)
    nan = float("nan")
    record = AttemptRecord(
        attempt=state.attempt,
        label="" if state.retry is None else state.retry.label,
        restart="" if state.retry is None else state.retry.restart,
        searches=state.searches - state.attempt_searches,
        updates=state.updates,
        reason=reason,
        met=not misses,
        misses=tuple(misses),
        initial_cost=state.history[0] if state.history else nan,
        final_cost=state.history[-1] if state.history else nan,
        cop_error_mm=None if b is None else b.cop_error_mm,
        foot_error_mm=None if b is None else b.foot_error_mm,
        load_errors={} if b is None else {str(k): float(v) for k, v in b.load_errors.items()},
        rejected=len(state.rejected),
        retryable=retryable,
    )
    state.attempts.append(record)
    client.set(KEY_SEARCH, state, overwrite=True)
    return record


def _ended(state: SearchState) -> AttemptRecord | None:
    """The record of the current attempt, once it ended."""
    last = state.attempts[-1] if state.attempts else None
    return last if last is not None and last.attempt == state.attempt else None


class GoalsMet(py_trees.behaviour.Behaviour):
    """The end of an attempt: SUCCESS when its last base point meets the goals.

    FAILURE otherwise, without ``/proprio/abort`` (a miss, not a fault: the
    attempts selector goes on to the next attempt).  Either way the attempt
    is recorded (:func:`end_attempt`, with the stopping rule as its reason).

    Lifecycle: ``setup()`` nothing; ``update()`` one tick, no move.
    """

    def __init__(self, name: str = "Goals met?"):
        super().__init__(name=name)
        self.blackboard = attach_client(self, write=(KEY_SEARCH,))

    def update(self) -> Status:
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        record = _ended(state) or end_attempt(self.blackboard, state, state.reason or "unfinished")
        self.feedback_message = "met" if record.met else "missed: " + ", ".join(record.misses)
        return Status.SUCCESS if record.met else Status.FAILURE


class RetryAllowed(py_trees.behaviour.Behaviour):
    """Heads a retry: SUCCESS when the attempt before missed (it was recorded,
    not met, and a retry may repair it) and no leaf failed for a fault; else
    FAILURE, so a fault is never retried.

    Lifecycle: ``setup()`` nothing; ``update()`` one tick, no move.
    """

    def __init__(self, name: str = "Retry?"):
        super().__init__(name=name)
        self.blackboard = attach_client(self, read=(KEY_SEARCH, KEY_ABORT))

    def update(self) -> Status:
        if read_optional(self.blackboard, KEY_ABORT, None) is not None:
            self.feedback_message = "a fault: no retry"
            return Status.FAILURE
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        last = _ended(state)
        if last is None or last.met or not last.retryable:
            self.feedback_message = "nothing a retry repairs"
            return Status.FAILURE
        self.feedback_message = f"attempt {last.attempt} missed ({last.reason})"
        return Status.SUCCESS


def entry_waypoints(
    start: dict[str, float], target: dict[str, float], max_step_rad: float
) -> list[dict[str, float]]:
    """The straight path in joint space from ``start`` to ``target`` in waypoints
    that change no joint by more than ``max_step_rad`` from one to the next.

    Joints of ``target`` missing from ``start`` go straight to their target
    (nothing is known of where they are); the last waypoint is ``target``.
    """
    if not max_step_rad > 0.0:
        raise ValueError(f"max_step_rad must be > 0, got {max_step_rad}")
    travel = max((abs(q - start[j]) for j, q in target.items() if j in start), default=0.0)
    n = max(1, math.ceil(travel / max_step_rad - 1e-9))
    out = []
    for k in range(1, n + 1):
        f = k / n
        out.append({j: start[j] + f * (q - start[j]) if j in start else q
                    for j, q in target.items()})  # fmt: skip
    out[-1] = dict(target)
    return out


class MoveToEntry(WaypointMove):
    """Move back to where the transition started (a retry with ``restart: entry``).

    The target is the current search's ``entry_posture`` (every joint the
    tree had commanded when the transition began); the path is a straight
    line in joint space from the last commanded posture, cut into
    waypoints no joint changes by more than ``max_step_rad`` between
    (:func:`entry_waypoints`).  Lifecycle as
    :class:`~proprio.behaviours.motion.WaypointMove` (FAILURE, abort kind
    "missing_posture", without an entry posture), each command checked as
    the search checks its moves: the support foot must carry the robot, the
    free foot may be unloaded.
    """

    def __init__(self, transition: str, max_step_rad: float, **kwargs: Any):
        super().__init__(kwargs.pop("name", None) or f"Back to the entry of {transition}", **kwargs)
        if not max_step_rad > 0.0:
            raise ValueError(f"max_step_rad must be > 0, got {max_step_rad}")
        self.max_step_rad = max_step_rad

    def waypoints(self) -> list[dict[str, float]]:
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        if not state.entry_posture:
            raise LookupError(f"{self.name}: the transition's entry posture is not known")
        commanded = dict(read_optional(self.blackboard, KEY_COMMANDED, {}))
        missing = [j for j in state.entry_posture if j not in commanded]
        if missing:
            measured = self._driver().read_joints()
            commanded.update({j: measured[j] for j in missing if j in measured})
        return entry_waypoints(commanded, dict(state.entry_posture), self.max_step_rad)

    def support(self) -> tuple[Side, ...]:
        """The transition's support foot only: the entry of a slide or a lift has the
        free foot unloaded, as the search that left it had."""
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        return (state.spec.objective.base_side,)


class RestartSearch(py_trees.behaviour.Behaviour):
    """Begin attempt ``attempt`` of a transition: a fresh search with ``retry``'s settings.

    Writes a new SearchState for ``retry.apply(spec)`` (``spec`` as
    SetObjective takes it: the plan's, or the one MeasureParameters
    resolved again), based where the robot was last commanded; it carries
    over the transition's start time, its searches so far, the attempt
    records and what is known of its entry (module docstring).  The
    optimizers see a new search, so they begin without memory: fresh
    probes, no inherited model.

    Lifecycle: ``setup(driver=...)`` keeps the driver; ``update()`` one
    tick, SUCCESS (no move).
    """

    def __init__(self, spec: TransitionSpec, retry: RetrySpec, attempt: int, attempts: int):
        super().__init__(name=f"Restart {spec.name} ({retry.label})")
        self.spec, self.retry, self.attempt, self.attempts = spec, retry, attempt, attempts
        self.blackboard = attach_client(
            self, read=(KEY_COMMANDED, KEY_REPLANNED), write=(KEY_SEARCH,)
        )
        self.driver: Driver | None = None

    def setup(self, **kwargs: Any) -> None:
        self.driver = require(kwargs, "driver", self.name)

    def update(self) -> Status:
        assert self.driver is not None, "setup(driver=...) was not called"
        previous: SearchState = self.blackboard.get(KEY_SEARCH)
        if previous.name != self.spec.name:
            raise RuntimeError(f"{self.name}: the search on the blackboard is {previous.name!r}")
        spec = read_optional(self.blackboard, KEY_REPLANNED, {}).get(self.spec.name, self.spec)
        spec = self.retry.apply(spec)
        commanded = read_optional(self.blackboard, KEY_COMMANDED, {})
        missing = [j for j in spec.joints if j not in commanded]
        measured = self.driver.read_joints() if missing else {}
        raw = {j: commanded[j] if j in commanded else measured[j] for j in spec.joints}
        base, _ = clamp_to_limits(raw, self.driver.joint_limits())
        state = SearchState(
            spec=spec,
            base_q=base,
            t_start=previous.t_start,
            entry_measurement=previous.entry_measurement,
            searches=previous.searches,
            attempt=self.attempt,
            retry=self.retry,
            attempts=previous.attempts,
            attempt_searches=previous.searches,
            attempt_updates=previous.attempt_updates + previous.updates,
            entry_posture=previous.entry_posture,
            entry_error_mm=previous.entry_error_mm,
            entry_of=previous.entry_of,
        )
        if self.retry.restart == "here":
            # the path so far stays the start of the stored trajectory, and the
            # motion is measured from where the transition's motion began
            state.replayed = [*previous.replayed, *previous.base_points]
            state.first_measurement = (
                previous.entry_measurement
                if previous.spec.start_from is not None
                else previous.first_measurement
            )
        self.blackboard.set(KEY_SEARCH, state, overwrite=True)
        self.feedback_message = f"attempt {self.attempt}/{self.attempts}: q0 = {base}"
        return Status.SUCCESS


class AcceptMiss(py_trees.behaviour.Behaviour):
    """The last fallback of the attempts: every attempt missed.

    SUCCESS (the transition's result is stored next, the last attempt's,
    as missed), unless a leaf failed for a fault (``/proprio/abort``):
    then FAILURE, so the fault ends the run.  ``on_miss`` only names it in
    the tree; :class:`StopIfMissed` stops the run after the store.

    Lifecycle: ``setup()`` nothing; ``update()`` one tick, no move.
    """

    def __init__(self, on_miss: OnMiss):
        action = "store it and stop" if on_miss == "stop" else "store it and go on"
        super().__init__(name=f"After a miss: {action}")
        self.blackboard = attach_client(self, read=(KEY_SEARCH, KEY_ABORT))

    def update(self) -> Status:
        if read_optional(self.blackboard, KEY_ABORT, None) is not None:
            self.feedback_message = "a fault, not a miss"
            return Status.FAILURE
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        self.feedback_message = f"missed in {counted(len(state.attempts), 'attempt')}"
        return Status.SUCCESS


def missed_reason(state: SearchState) -> str:
    """Why the run stops after ``state``'s transition missed in every attempt."""
    last = state.attempts[-1] if state.attempts else None
    if last is None:
        return f"{state.name} missed its goals"
    how = f"the last, {last.label}, ended by" if last.label else "ended by"
    return (
        f"{state.name} missed its goals in {counted(len(state.attempts), 'attempt')}: "
        f"{', '.join(last.misses) or 'not measured'} ({how} {last.reason})"
    )


class StopIfMissed(py_trees.behaviour.Behaviour):
    """After a transition with ``on_miss: stop`` was stored: SUCCESS when its last
    attempt met its goals, else FAILURE with ``/proprio/abort`` (kind
    ``goals_missed``, naming the transition, the goals missed and why): the
    run ends there and the robot holds.

    Lifecycle: ``setup(driver=...)`` keeps the driver (for the time);
    ``update()`` one tick, no move.
    """

    def __init__(self, transition: str):
        super().__init__(name="Stop if missed")
        self.transition = transition
        self.blackboard = attach_client(self, read=(KEY_SEARCH,), write=(KEY_ABORT,))
        self.driver: Driver | None = None

    def setup(self, **kwargs: Any) -> None:
        self.driver = kwargs.get("driver")  # type: ignore[assignment]

    def update(self) -> Status:
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        if state.name != self.transition:
            raise RuntimeError(f"{self.name}: the search on the blackboard is {state.name!r}")
        last = state.attempts[-1] if state.attempts else None
        if last is not None and last.met:
            self.feedback_message = "met"
            return Status.SUCCESS
        reason = missed_reason(state)
        write_abort(
            self.blackboard,
            kind=ABORT_GOALS_MISSED,
            reason=reason,
            leaf=self.name,
            transition=state.name,
            t=None if self.driver is None else self.driver.now(),
        )
        self.feedback_message = reason
        return Status.FAILURE
