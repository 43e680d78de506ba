"""Update: the gradient from the probes, one optimizer step, and the move.

Gradient (finite differences of measured costs): for each searched joint j,

    g_j = (f(q + d+ e_j) - f(q - d- e_j)) / (d+ + d-)

with d+, d- the offsets actually commanded (equal to the perturbation for a
central difference; shortened by a limit; zero on a side at its limit, where
f(q) stands in: a one-sided difference).

Optimizers (``TransitionSpec.optimizer``):

- ``gradient_descent``: d = -eta g (the paper's experiments).
- ``armijo``: trial points q_t = q + t d0 with d0 = -eta g (within the step
  bound) and t = 1, shrink, shrink^2, ...; each trial is an extra search
  (moved to, settled, measured).  The first trial with sufficient decrease
  f(q_t) <= f(q) + c g.(q_t - q) is accepted (with the clamped q_t;
  unclamped this is the spec's f(q) - c eta t |g|^2).  Its measurement
  becomes the new base cost, so no separate base measurement follows an
  Armijo update.  If no trial passes within ``armijo_max_trials``, the robot
  returns to q, f(q) is recorded again and the next convergence check stops
  on ``min_improvement`` (a repeated cost differs by 0).

- ``levenberg_marquardt``: J_j = (r(q + d+ e_j) - r(q - d- e_j)) / (d+ + d-)
  from the residual vectors of the same probes (no extra search), and
  d = -(J^T J + lambda diag(J^T J))^-1 J^T r(q).  lambda adapts between
  updates (x4 after f rose, /3 after it fell), kept in ``SearchState.lm_lambda``.

Every step is scaled so that no joint moves more than ``max_step_rad``
(keeping the descent direction) and then clipped to the joint limits.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status

from behaviours.blackboard import (
    KEY_ABORT,
    KEY_COMMANDED,
    KEY_SEARCH,
    Probe,
    SearchState,
    attach_client,
    read_optional,
    write_abort,
)
from behaviours.collaborators import SearchLogger, Sensor, require
from behaviours.cost import evaluate
from behaviours.measure import MeasureError, take_measurement
from behaviours.motion import FALLEN_REASON, MoveWatchdogError, PostureCommand
from behaviours.safety import FALL_TILT_RAD, MIN_SUPPORT_LOAD_N, safe_targets
from drivers.base import (
    DEFAULT_MAX_SPEED_RAD_S,
    DEFAULT_SETTLE_TIMEOUT_S,
    Driver,
    JointLimitError,
)

__all__ = [
    "MIN_DIFFERENCE_SPAN_RAD",
    "GradientError",
    "Update",
    "armijo_sufficient_decrease",
    "central_difference_gradient",
    "central_difference_jacobian",
    "descent_step",
    "levenberg_marquardt_step",
]

#: Levenberg-Marquardt damping bounds and adaptation factors.
LM_LAMBDA_MIN, LM_LAMBDA_MAX = 1e-4, 1e4
LM_RAISE, LM_LOWER = 4.0, 3.0
#: A joint this close to a limit (rad) counts as at the limit for the LM step.
LIMIT_MARGIN_RAD = 1e-3

#: Probe spans (d+ + d-) below this (rad) give no derivative: g_j = 0.
MIN_DIFFERENCE_SPAN_RAD = 1e-9


class GradientError(RuntimeError):
    """The probes of an update do not cover every searched joint on both sides."""


def central_difference_gradient(probes: Sequence[Probe], joints: Sequence[str]) -> np.ndarray:
    """g over ``joints`` from one + and one - probe per joint (see module doc)."""
    g = np.zeros(len(joints))
    for i, j in enumerate(joints):
        plus = [p for p in probes if p.kind == "probe" and p.joint == j and p.sign > 0]
        minus = [p for p in probes if p.kind == "probe" and p.joint == j and p.sign < 0]
        if not plus or not minus:
            raise GradientError(
                f"joint {j}: need a + and a - probe, have {len(plus)} + and {len(minus)} -"
            )
        p, m = plus[-1], minus[-1]
        span = p.delta_rad - m.delta_rad
        g[i] = 0.0 if span < MIN_DIFFERENCE_SPAN_RAD else (p.cost - m.cost) / span
    return g


def _probe_pair(probes: Sequence[Probe], joint: str) -> tuple[Probe, Probe]:
    plus = [p for p in probes if p.kind == "probe" and p.joint == joint and p.sign > 0]
    minus = [p for p in probes if p.kind == "probe" and p.joint == joint and p.sign < 0]
    if not plus or not minus:
        raise GradientError(
            f"joint {joint}: need a + and a - probe, have {len(plus)} + and {len(minus)} -"
        )
    return plus[-1], minus[-1]


def central_difference_jacobian(probes: Sequence[Probe], joints: Sequence[str]) -> np.ndarray:
    """J (len(r) x n) of the weighted residual from one + and one - probe per joint."""
    cols = []
    for j in joints:
        p, m = _probe_pair(probes, j)
        span = p.delta_rad - m.delta_rad
        diff = np.asarray(p.residual, dtype=float) - np.asarray(m.residual, dtype=float)
        cols.append(np.zeros_like(diff) if span < MIN_DIFFERENCE_SPAN_RAD else diff / span)
    return np.column_stack(cols)


def levenberg_marquardt_step(J: np.ndarray, r: np.ndarray, lam: float) -> np.ndarray:
    """d solving (J^T J + lam diag(J^T J)) d = -J^T r (Marquardt's scaling).

    The diagonal is floored at a small fraction of its largest entry so that a
    joint the objective does not see gets a tiny step rather than a singular
    system.
    """
    JtJ = J.T @ J
    diag = np.diag(JtJ).copy()
    floor = 1e-6 * max(float(diag.max()) if diag.size else 0.0, 1e-12)
    A = JtJ + lam * np.diag(np.maximum(diag, floor))
    return -np.linalg.solve(A, J.T @ np.asarray(r, dtype=float))


def descent_step(gradient: np.ndarray, step: float, max_step_rad: float) -> np.ndarray:
    """d = -step * g, scaled down uniformly so that max |d_j| <= max_step_rad."""
    d = -float(step) * np.asarray(gradient, dtype=float)
    biggest = float(np.max(np.abs(d))) if d.size else 0.0
    if biggest > max_step_rad > 0.0:
        d *= max_step_rad / biggest
    elif max_step_rad <= 0.0:
        d[:] = 0.0
    return d


def armijo_sufficient_decrease(
    f0: float, f_trial: float, gradient: np.ndarray, displacement: np.ndarray, c: float
) -> bool:
    """f_trial <= f0 + c * g.(q_trial - q)."""
    return bool(f_trial <= f0 + c * float(np.dot(gradient, displacement)))


class Update(py_trees.behaviour.Behaviour):
    """Gradient, optimizer step, clamp, move (see the module docstring).

    Lifecycle:

    - ``setup(driver=..., sensor=..., logger=None)``: keeps the collaborators
      (the sensor and logger serve Armijo trial searches).
    - ``initialise()``: computes g from ``SearchState.probes`` (stored in
      ``SearchState.gradients``), the first candidate q_new (bounded by the
      step bound and the limits) and begins the move.
    - ``update()``: RUNNING while moving (and, for Armijo, while trials are
      measured and retried); SUCCESS once the robot settled at the new base
      point: ``base_q`` and ``updates`` advance and the probes are cleared;
      FAILURE with ``/proprio/abort`` on a fall, a refused target, a failed
      trial measurement or the move watchdog.
    - ``terminate(INVALID)``: cancels a move in progress.
    """

    def __init__(
        self,
        name: str = "Update",
        *,
        max_speed_rad_s: float = DEFAULT_MAX_SPEED_RAD_S,
        timeout_s: float = DEFAULT_SETTLE_TIMEOUT_S,
        max_tilt_rad: float = FALL_TILT_RAD,
        min_support_load_n: float = MIN_SUPPORT_LOAD_N,
    ):
        super().__init__(name=name)
        self.max_speed_rad_s, self.timeout_s = max_speed_rad_s, timeout_s
        self.max_tilt_rad, self.min_support_load_n = max_tilt_rad, min_support_load_n
        self.blackboard = attach_client(self, write=(KEY_SEARCH, KEY_COMMANDED, KEY_ABORT))
        self.driver: Driver | None = None
        self.sensor: Sensor | None = None
        self.search_log: SearchLogger | None = None
        self._command: PostureCommand | None = None
        self._error: tuple[str, str] | None = None
        self._phase = "idle"  # "step" | "trial" | "return"
        self._gradient = np.zeros(0)
        self._d0 = np.zeros(0)  # first displacement: -eta g within the step bound
        self._t = 1.0  # fraction of _d0 tried (Armijo shrinks it)
        self._trials = 0
        self._target: dict[str, float] = {}

    def setup(self, **kwargs: Any) -> None:
        self.driver = require(kwargs, "driver", self.name)
        self.sensor = kwargs.get("sensor")
        self.search_log = kwargs.get("logger")

    # --- lifecycle -------------------------------------------------------
    def initialise(self) -> None:
        assert self.driver is not None, "setup(driver=...) was not called"
        self._command, self._error, self._trials = None, None, 0
        state = self._state()
        spec = state.spec
        try:
            self._gradient = central_difference_gradient(state.probes, spec.joints)
        except GradientError as e:
            self._error = ("internal", str(e))
            return
        state.gradients.append(dict(zip(spec.joints, self._gradient.tolist(), strict=True)))
        if spec.optimizer.kind == "levenberg_marquardt":
            self._d0 = self._lm_displacement(state)
        else:
            self._d0 = descent_step(self._gradient, spec.optimizer.step, spec.max_step_rad)
        self._t = 1.0
        if spec.optimizer.kind == "armijo":
            if self.sensor is None:
                self._error = ("internal", f"{self.name}: Armijo needs setup(sensor=...)")
                return
            self._phase = "trial"
        else:
            self._phase = "step"
        self._begin(self._candidate(state, self._t))
        self.blackboard.set(KEY_SEARCH, state, overwrite=True)

    def update(self) -> Status:
        if self._error is not None:
            return self._fail(*self._error)
        assert self._command is not None
        try:
            report = self._command.poll()
        except MoveWatchdogError as e:
            return self._fail("watchdog", str(e))
        if report is None:
            return Status.RUNNING
        if report.reason == FALLEN_REASON:
            return self._fail("fallen", f"robot fell during {self.name} ({self._phase}): {report}")
        state = self._state()
        if not report.settled:
            state.timeouts.append(
                {
                    "update": state.updates,
                    "label": f"{self.name} {self._phase}",
                    "reason": report.reason,
                    "max_joint_error_rad": report.max_joint_error_rad,
                }
            )
        if self._phase == "step":
            self._advance(state, self._target)
            return Status.SUCCESS
        if self._phase == "return":
            state.armijo_failures += 1
            self._advance(state, dict(state.base_q))
            state.record_base(state.history[-1], None)
            self.blackboard.set(KEY_SEARCH, state, overwrite=True)
            self.feedback_message = "no Armijo trial decreased f: stayed at the base point"
            return Status.SUCCESS
        return self._after_trial(state)

    def terminate(self, new_status: Status) -> None:
        if self._command is not None and new_status == Status.INVALID:
            self._command.cancel()
        self._command = None

    # --- helpers ---------------------------------------------------------
    def _lm_displacement(self, state: SearchState) -> np.ndarray:
        """The damped Gauss-Newton step at the base point, within the step bound."""
        spec = state.spec
        J = central_difference_jacobian(state.probes, spec.joints)
        if state.base_measurement is not None:
            r = evaluate(state.base_measurement, spec.objective).residual
        else:  # the midpoint of the probes stands in for r(q)
            r = np.mean([np.asarray(p.residual) for p in state.probes if p.kind == "probe"], 0)
        lam = state.lm_lambda if state.lm_lambda is not None else spec.optimizer.lm_damping
        if state.lm_lambda is not None and len(state.history) >= 2:
            rose = state.history[-1] > state.history[-2]
            lam = lam * LM_RAISE if rose else lam / LM_LOWER
        state.lm_lambda = float(np.clip(lam, LM_LAMBDA_MIN, LM_LAMBDA_MAX))
        d = levenberg_marquardt_step(J, r, state.lm_lambda)
        # Projected step: a joint at a limit whose step points further out is
        # dropped and the others re-solved, so clipping never bends the step.
        assert self.driver is not None
        limits = self.driver.joint_limits()
        q = state.base_vector()
        free = np.ones(len(spec.joints), dtype=bool)
        for _ in range(len(spec.joints)):
            blocked = [
                i for i, j in enumerate(spec.joints)
                if free[i] and ((d[i] > 0 and q[i] >= limits[j].upper_rad - LIMIT_MARGIN_RAD)
                                or (d[i] < 0 and q[i] <= limits[j].lower_rad + LIMIT_MARGIN_RAD))
            ]
            if not blocked:
                break
            free[blocked] = False
            d = np.zeros(len(spec.joints))
            if free.any():
                d[free] = levenberg_marquardt_step(J[:, free], r, state.lm_lambda)
        biggest = float(np.max(np.abs(d))) if d.size else 0.0
        if biggest > spec.max_step_rad > 0.0:
            d *= spec.max_step_rad / biggest
        return d

    def _state(self) -> SearchState:
        return self.blackboard.get(KEY_SEARCH)

    def _candidate(self, state: SearchState, t: float) -> dict[str, float]:
        """base + t * d0, step-bounded and clipped to the limits."""
        assert self.driver is not None
        spec = state.spec
        wanted = {j: state.base_q[j] + t * float(self._d0[i]) for i, j in enumerate(spec.joints)}
        targets, clamped = safe_targets(
            wanted, state.base_q, self.driver.joint_limits(), spec.max_step_rad
        )
        if clamped:
            state.clamped.append(
                {"update": state.updates, "joints": list(clamped), "phase": self._phase}
            )
        return targets

    def _begin(self, targets: dict[str, float]) -> None:
        assert self.driver is not None
        self._target = targets
        try:
            self._command = PostureCommand(
                self.driver,
                targets,
                max_speed_rad_s=self.max_speed_rad_s,
                timeout_s=self.timeout_s,
            )
        except JointLimitError as e:
            self._error = ("joint_limit", str(e))
            return
        commanded = dict(read_optional(self.blackboard, KEY_COMMANDED, {}))
        commanded.update(targets)
        self.blackboard.set(KEY_COMMANDED, commanded, overwrite=True)

    def _advance(self, state: SearchState, q_new: dict[str, float]) -> None:
        state.base_q = dict(q_new)
        state.updates += 1
        state.probes = []
        state.pending = None
        self.blackboard.set(KEY_SEARCH, state, overwrite=True)
        self.feedback_message = f"update {state.updates}: q = {q_new}"

    def _after_trial(self, state: SearchState) -> Status:
        assert self.driver is not None and self.sensor is not None
        opt = state.spec.optimizer
        try:
            sample = take_measurement(
                state,
                sensor=self.sensor,
                driver=self.driver,
                logger=self.search_log,
                kind="trial",
                q_commanded=self._target,
                sign=0,
                max_tilt_rad=self.max_tilt_rad,
                min_support_load_n=self.min_support_load_n,
            )
        except MeasureError as e:
            return self._fail(e.kind, e.reason)
        state.armijo_trials += 1
        self._trials += 1
        q0 = state.base_vector()
        qt = np.array([self._target[j] for j in state.spec.joints])
        f0 = state.history[-1]
        if armijo_sufficient_decrease(f0, sample.cost, self._gradient, qt - q0, opt.armijo_c):
            self._advance(state, self._target)
            state.record_base(sample.cost, sample.measurement)
            self.blackboard.set(KEY_SEARCH, state, overwrite=True)
            self.feedback_message = f"Armijo accepted t = {self._t:.4g} ({self._trials} trial(s))"
            return Status.SUCCESS
        if self._trials < opt.armijo_max_trials:
            self._t *= opt.armijo_shrink
            self._begin(self._candidate(state, self._t))
        else:
            self._phase = "return"
            self._begin(dict(state.base_q))
        self.blackboard.set(KEY_SEARCH, state, overwrite=True)
        if self._error is not None:
            return self._fail(*self._error)
        return Status.RUNNING

    def _fail(self, kind: str, reason: str) -> Status:
        state = read_optional(self.blackboard, KEY_SEARCH, None)
        write_abort(
            self.blackboard,
            kind=kind,
            reason=reason,
            leaf=self.name,
            transition=state.name if state is not None else None,
            t=self.driver.now() if self.driver is not None else None,
        )
        self.feedback_message = f"{kind}: {reason}"
        return Status.FAILURE
