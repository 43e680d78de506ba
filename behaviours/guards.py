"""Contact guards: a search must not carry a broken contact forward.

The measured mechanism: a lightly loaded foot is held by friction and slips
when the closed chain of both legs is strained (the unloads); a probe or a
trial that slips it, loads a freed foot again, or presses one shoe plate on
the other, measures another contact state than the model describes, and
averaged into the model it misleads every step after it.  The guards of a
transition (``guards:`` in the task file,
:class:`~proprio.tasks.plan.GuardSpec`) are condition leaves in its tree:

- ``Entry within E mm?`` (``max_entry_error_mm``): the stance the transition
  starts from, the previous transition's last base point, is within E mm
  of that transition's CoP and foot goals; else the attempt misses ("entry
  off", which no retry repairs).  Not judged where that stance is unknown
  (the first transition, after a resume or a calibration step).
- ``Free foot unloaded?`` (``start_free_load_max``): the free foot, the one
  that is not the floating base, carries at most that share of the weight
  at the attempt's first base point; else the attempt misses ("free foot
  loaded") before its search moves anything.
- ``Reject if the contact changed`` (a trial) and ``Leave out probes that
  changed the contact`` (an update's probes): a measured point at which
  :func:`contact_change` finds the free foot loaded again, the plates
  closer than allowed, or either foot slipped, is not judged and not
  fitted: the optimizer rejects the trial (``reject``: the trust region
  shrinks and tries a shorter step, or gives up and probes afresh), the
  model is fitted without the probe.  When every probe of an update is left
  out the attempt misses ("contact changed at every probe"), for a retry
  with smaller probes to try.

Load shares and the plate gap are read from the measurement as the sensor
reports them (no extra search); a slip is a shoe's position on the floor in
the world frame (the camera's): the support shoe's from the attempt's first
base point, the free shoe's from the base point.
"""

from __future__ import annotations

import math

import numpy as np
import py_trees
from py_trees.common import Status

from proprio.behaviours.attempts import end_attempt
from proprio.behaviours.blackboard import KEY_SEARCH, SearchState, attach_client
from proprio.contracts import Side
from proprio.sensing.measurement import Measurement
from proprio.tasks.mirroring import other_side
from proprio.tasks.plan import TransitionSpec

__all__ = [
    "MISS_ENTRY_OFF",
    "MISS_EVERY_PROBE",
    "MISS_FREE_FOOT_LOADED",
    "EntryWithin",
    "FreeFootUnloaded",
    "LeaveOutProbes",
    "contact_change",
    "load_share",
    "shoe_moved_mm",
]

#: Reasons an attempt ends early (``AttemptRecord.reason``).
MISS_ENTRY_OFF = "entry off"
MISS_FREE_FOOT_LOADED = "free foot loaded"
MISS_EVERY_PROBE = "contact changed at every probe"


def load_share(measurement: Measurement | None, side: Side) -> float | None:
    """``side``'s share of the measured weight, or None without a usable total."""
    if measurement is None:
        return None
    total = float(measurement.grf_n)
    if not math.isfinite(total) or total <= 0.0:
        return None
    return float(measurement.grf_side_n.get(side, 0.0)) / total


def _gap_mm(measurement: Measurement | None) -> float | None:
    gap = None if measurement is None else measurement.shoe_gap_m
    return None if gap is None or not math.isfinite(gap) else 1000.0 * float(gap)


def shoe_moved_mm(start: Measurement | None, measurement: Measurement, side: Side) -> float | None:
    """How far shoe ``side`` moved on the floor (x, y in the world frame, mm)
    from ``start`` to ``measurement``; None where either lacks the shoe."""
    if start is None or side not in start.feet_world or side not in measurement.feet_world:
        return None
    a = np.asarray(start.feet_world[side], dtype=float)[:2, 3]
    b = np.asarray(measurement.feet_world[side], dtype=float)[:2, 3]
    return 1000.0 * float(np.linalg.norm(b - a))


def contact_change(
    spec: TransitionSpec,
    base: Measurement | None,
    measurement: Measurement,
    start: Measurement | None,
) -> str | None:
    """Why ``measurement`` (a probe or a trial) changes the contact, or None.

    Against the base point's ``base``: the free foot loaded above
    ``free_load_max`` from at most it; the plates closer than
    ``min_plate_gap_mm`` from at least it (where both report the gap).
    Against the attempt's first base point ``start``: the support foot moved
    more than ``support_slip_max_mm``.  Against ``base`` again: the free foot
    moved more than ``free_slip_max_mm``.  A guard left out is not checked.
    """
    g = spec.guards
    support = spec.objective.base_side
    free = other_side(support)
    if g.free_load_max is not None:
        share, before = load_share(measurement, free), load_share(base, free)
        loaded = share is not None and share > g.free_load_max
        if loaded and (before is None or before <= g.free_load_max):
            return (
                f"the free ({free}) foot loaded again: {share:.2f} of the weight "
                f"> {g.free_load_max:g}"
            )
    if g.min_plate_gap_mm is not None:
        gap, before_gap = _gap_mm(measurement), _gap_mm(base)
        close = gap is not None and gap < g.min_plate_gap_mm
        if close and (before_gap is None or before_gap >= g.min_plate_gap_mm):
            return f"the shoe plates {gap:.1f} mm apart < {g.min_plate_gap_mm:g}"
    if g.support_slip_max_mm is not None:
        slip = shoe_moved_mm(start, measurement, support)
        if slip is not None and slip > g.support_slip_max_mm:
            return f"the support ({support}) foot slipped {slip:.1f} mm > {g.support_slip_max_mm:g}"
    if g.free_slip_max_mm is not None:
        slip = shoe_moved_mm(base, measurement, free)
        if slip is not None and slip > g.free_slip_max_mm:
            return f"the free ({free}) foot slipped {slip:.1f} mm > {g.free_slip_max_mm:g}"
    return None


class EntryWithin(py_trees.behaviour.Behaviour):
    """SUCCESS when the stance the transition starts from is within ``max_mm`` of
    the previous transition's goals (``SearchState.entry_error_mm``), or is
    not known; else the attempt is recorded as missed ("entry off", not to
    be retried) and FAILURE, without ``/proprio/abort``.

    Lifecycle: ``setup()`` nothing; ``update()`` one tick, no move.
    """

    def __init__(self, max_mm: float):
        super().__init__(name=f"Entry within {max_mm:g} mm?")
        self.max_mm = max_mm
        self.blackboard = attach_client(self, write=(KEY_SEARCH,))

    def update(self) -> Status:
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        error = state.entry_error_mm
        if error is None:
            self.feedback_message = "the stance at entry is not known"
            return Status.SUCCESS
        if error <= self.max_mm:
            self.feedback_message = f"{error:.1f} mm off {state.entry_of}'s goals"
            return Status.SUCCESS
        miss = f"{MISS_ENTRY_OFF}: the stance is {error:.1f} mm off {state.entry_of}'s goals"
        end_attempt(
            self.blackboard,
            state,
            MISS_ENTRY_OFF,
            (f"{miss} > {self.max_mm:g}",),
            retryable=False,
        )
        self.feedback_message = miss
        return Status.FAILURE


class FreeFootUnloaded(py_trees.behaviour.Behaviour):
    """SUCCESS when the free foot carries at most ``max_share`` of the weight at
    the attempt's first base point; else the attempt is recorded as missed
    ("free foot loaded") and FAILURE, without ``/proprio/abort``: a slide or
    a lift does not drag a loaded foot.

    Lifecycle: ``setup()`` nothing; ``update()`` one tick, no move.
    """

    def __init__(self, max_share: float):
        super().__init__(name=f"Free foot unloaded (at most {max_share:g})?")
        self.max_share = max_share
        self.blackboard = attach_client(self, write=(KEY_SEARCH,))

    def update(self) -> Status:
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        free = other_side(state.spec.objective.base_side)
        share = load_share(state.base_measurement, free)
        if share is not None and share <= self.max_share:
            self.feedback_message = f"the {free} foot carries {share:.2f} of the weight"
            return Status.SUCCESS
        carried = "an unknown share" if share is None else f"{share:.2f}"
        miss = (
            f"{MISS_FREE_FOOT_LOADED}: the {free} foot carries {carried} of the weight "
            f"> {self.max_share:g}"
        )
        end_attempt(self.blackboard, state, MISS_FREE_FOOT_LOADED, (miss,))
        self.feedback_message = miss
        return Status.FAILURE


class LeaveOutProbes(py_trees.behaviour.Behaviour):
    """After an update's probes: leave out of ``SearchState.probes`` those that
    changed the contact (:func:`contact_change`), noting each in
    ``SearchState.rejected``.

    SUCCESS, unless every measured probe was left out: then the attempt is
    recorded as missed ("contact changed at every probe") and FAILURE,
    without ``/proprio/abort`` (a retry may probe more gently).

    Lifecycle: ``setup()`` nothing; ``update()`` one tick, no move.
    """

    def __init__(self, name: str = "Leave out probes that changed the contact"):
        super().__init__(name=name)
        self.blackboard = attach_client(self, write=(KEY_SEARCH,))

    def update(self) -> Status:
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        kept, why = [], None
        for p in state.probes:
            change = None
            if p.kind == "probe" and p.measurement is not None:
                change = contact_change(
                    state.spec, state.base_measurement, p.measurement, state.start_measurement
                )
            if change is None:
                kept.append(p)
                continue
            why = change
            state.rejected.append(
                {
                    "update": state.updates,
                    "kind": "probe",
                    "joint": p.joint,
                    "sign": p.sign,
                    "reason": change,
                }
            )
        left_out = len(state.probes) - len(kept)
        state.probes = kept
        if left_out and not any(p.search_index is not None for p in kept):
            end_attempt(self.blackboard, state, MISS_EVERY_PROBE, (f"{MISS_EVERY_PROBE}: {why}",))
            self.feedback_message = f"{MISS_EVERY_PROBE}: {why}"
            return Status.FAILURE
        self.blackboard.set(KEY_SEARCH, state, overwrite=True)
        self.feedback_message = f"left out {left_out} probe(s)" if left_out else "contact kept"
        return Status.SUCCESS
