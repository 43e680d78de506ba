"""MFSC in a plan: the subtree of each calibration step, checked before it runs."""

from __future__ import annotations

import difflib
import math
from pathlib import Path

import py_trees

from proprio.behaviours.builder import PlanBuildError
from proprio.behaviours.calibration.leaves import Fit, RecordReference, Replay, parse_source
from proprio.behaviours.calibration.records import CALIBRATION_FILE
from proprio.contracts import DEFAULT_MAX_SPEED_RAD_S, DEFAULT_SETTLE_TIMEOUT_S
from proprio.tasks.plan import CalibrationSpec, Plan

# --------------------------------------------------------------------------- factory


def check_calibration_steps(plan: Plan) -> None:
    """Raise PlanBuildError unless the plan's calibration steps can work.

    Checked before anything moves: every ``record_reference`` source names a
    transition that comes earlier in the plan, and there is at least one
    transition before it; a ``replay`` has a ``record_reference`` before it;
    a ``fit`` has a ``replay`` after the last ``record_reference`` before it.
    """
    seen: list[str] = []
    recorded = replayed = False
    for i, step in enumerate(plan.steps):
        if step.transition is not None:
            seen.append(step.transition.name)
            continue
        spec = step.calibration
        if spec is None:
            continue
        where = f"plan {plan.name!r}, step {i + 1} ({spec.kind})"
        if spec.kind == "record_reference":
            names = parse_source(spec.source)
            for name in names:
                if name not in seen:
                    close = difflib.get_close_matches(name, seen, n=3)
                    hint = f"; did you mean {', '.join(close)}?" if close else ""
                    raise PlanBuildError(
                        f"{where}: source {name!r} is not a transition before this step{hint} "
                        f"(earlier transitions: {', '.join(seen) or 'none'})"
                    )
            if not seen:
                raise PlanBuildError(
                    f"{where}: no transition comes before it, so there are no postures to record"
                )
            recorded, replayed = True, False
        elif spec.kind == "replay":
            if not recorded:
                raise PlanBuildError(f"{where}: needs a record_reference step before it")
            replayed = True
        elif spec.kind == "fit" and not replayed:
            raise PlanBuildError(
                f"{where}: needs a replay step (after a record_reference) before it"
            )


def calibration_factory(
    spec: CalibrationSpec,
    out_dir: Path | str | None,
    *,
    plan: Plan | None = None,
    max_speed_rad_s: float = DEFAULT_MAX_SPEED_RAD_S,
    timeout_s: float = DEFAULT_SETTLE_TIMEOUT_S,
) -> py_trees.behaviour.Behaviour:
    """The leaf of one calibration step (``build_tree(calibration_factory=...)``).

    - ``record_reference``: :class:`RecordReference` over the transitions in
      ``source`` (all solved so far when empty), ``samples_per_posture``
      readings averaged per posture, after an unmeasured lead-in back to the
      first posture (see the posture walk);
    - ``replay``: :class:`Replay` (``source`` must be empty: it replays the
      reference recorded before it);
    - ``fit``: :class:`Fit` with ``test_fraction`` and ``weights`` (``source``
      must be empty), writing into ``out_dir`` (required).

    Raises PlanBuildError for a step that cannot work, before anything moves;
    with ``plan`` the step order and source names are checked too
    (:func:`check_calibration_steps`).  Use it as
    ``calibration_factory=lambda spec: calibration_factory(spec, out_dir, plan=plan)``.
    """
    where = f"calibration step {spec.kind!r}"
    if plan is not None:
        check_calibration_steps(plan)
    moves = {
        "max_speed_rad_s": max_speed_rad_s,
        "timeout_s": timeout_s,
    }
    out = None if out_dir is None else Path(out_dir)
    if spec.kind in ("replay", "fit") and spec.source.strip():
        raise PlanBuildError(
            f"{where}: source must be empty ({spec.source!r} given): it works on the reference "
            "recorded by the record_reference step before it"
        )
    if spec.kind == "record_reference":
        return RecordReference(
            parse_source(spec.source), readings=spec.samples_per_posture, out_dir=out, **moves
        )
    if spec.kind == "replay":
        return Replay(readings=spec.samples_per_posture, out_dir=out, **moves)
    if spec.kind == "fit":
        if out is None:
            raise PlanBuildError(f"{where}: needs a run directory to write {CALIBRATION_FILE}")
        if not 0.0 < spec.test_fraction < 1.0:
            raise PlanBuildError(
                f"{where}: test_fraction must be in (0, 1), got {spec.test_fraction}: the fit "
                "is judged (and committed) on held-out samples"
            )
        try:
            fit_weights = tuple(float(w) for w in spec.weights)
            if len(fit_weights) != 3 or not all(math.isfinite(w) for w in fit_weights):
                raise ValueError(f"weights must be three numbers, got {spec.weights!r}")
            _check_fit_weights(fit_weights)
        except ValueError as exc:
            raise PlanBuildError(f"{where}: {exc}") from exc
        return Fit(out, test_fraction=spec.test_fraction, weights=fit_weights)
    raise PlanBuildError(f"unknown calibration step kind {spec.kind!r}")


def _check_fit_weights(weights: tuple[float, ...]) -> None:
    """The weight checks of :func:`proprio.sensing.calibration.fit`, before anything moves."""
    if any(w < 0.0 for w in weights):
        raise ValueError(f"weights must be >= 0, got {list(weights)}")
    if weights[0] == 0.0 and weights[2] == 0.0:
        # Same rule as sensing.calibration.fit: a CoP-only fit has no scale.
        raise ValueError(
            "w_n and w_f are both zero: the CoP alone does not change when every (a, b) is "
            "scaled together, so the fit would have no scale"
        )
