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
  With ``jacobian_refresh`` N > 1 an update without probes (the builder
  skips them, :class:`~proprio.behaviours.optimizers.leaves.NeedJacobian`) takes J
  from the last one by a Broyden rank-1 update with the last step and the
  measured residual change (:mod:`proprio.behaviours.optimizers.broyden`).

- ``trust_region``: a linear model of r fitted to the points measured so
  far (:mod:`proprio.behaviours.optimizers.trust_region`); the step minimises the
  model inside the trust radius (Euclidean, ``tr_norm: ball``, or per joint,
  ``tr_norm: box``), the step bound and the joint limits; each trial is a
  search (moved to, settled, measured) and is accepted when the ratio of
  actual to predicted decrease reaches ``tr_accept`` (its measurement is the
  new base point, as for Armijo); a rejected trial refits the model and a
  shorter step is tried, at most ``tr_max_trials`` per update.  When none
  is accepted (or the radius fell below ``tr_min_radius``): with a model
  built from older points the update asks for fresh probes (no update is
  counted, the robot goes back to q); with a freshly probed model the last
  trial is taken anyway, at most ``tr_forced_steps`` times in a row (then
  probed afresh), and after that the robot returns to q and f(q) is
  recorded again (the search stops on ``min_improvement``).  A warm step
  that started within ``tr_warm_refine_mm`` of its goals (its inherited
  model marked ``refine_only`` by NeedJacobian), or that the inherited
  model's accepted steps brought there before any fresh probe, never asks
  for fresh probes: one trial search per step, and where the inherited
  model stops giving acceptable steps it stops as a freshly probed one
  would, instead of spending n probes per refresh on a posture already
  near its goals.

- ``spsa``: g from the two all-joint probes (:mod:`proprio.behaviours.optimizers.spsa`),
  d = -a_k g.

Every step is scaled so that no joint moves more than ``max_step_rad``
(keeping the descent direction) and then clipped to the joint limits.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status

from proprio.behaviours.blackboard import (
    KEY_ABORT,
    KEY_COMMANDED,
    KEY_SEARCH,
    Probe,
    SearchState,
    attach_client,
    read_optional,
    write_abort,
)
from proprio.behaviours.collaborators import SearchLogger, Sensor, require
from proprio.behaviours.cost import evaluate
from proprio.behaviours.measure import HeldRow, MeasureError, SearchSample, take_measurement
from proprio.behaviours.motion import (
    FALLEN_REASON,
    MoveWatchdogError,
    PostureCommand,
    start_posture_command,
)
from proprio.behaviours.optimizers import state as memory_of
from proprio.behaviours.optimizers.broyden import broyden_update
from proprio.behaviours.optimizers.leaves import near_goals, search_repeats
from proprio.behaviours.optimizers.noise import AveragingSensor, perturbation_for
from proprio.behaviours.optimizers.spsa import spsa_gains, spsa_gradient
from proprio.behaviours.optimizers.trust_region import (
    ball_step,
    box_step,
    contact_changed,
    fit_linear_model,
    predicted_decrease,
    step_bounds,
    update_radius,
)
from proprio.behaviours.optimizers.warm import StoredModel
from proprio.behaviours.perturb import perturbation_of
from proprio.behaviours.safety import FALL_TILT_RAD, MIN_SUPPORT_LOAD_N, safe_targets
from proprio.contracts import (
    DEFAULT_MAX_SPEED_RAD_S,
    DEFAULT_SETTLE_TIMEOUT_S,
    Driver,
    JointLimitError,
)
from proprio.errors import ProprioError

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
#: Trust region: a predicted decrease below this (cost units) is no step at all.
MIN_PREDICTED_DECREASE = 1e-12
#: Trust region: the model is fitted to at most this many points per joint.
MODEL_POINTS_PER_JOINT = 3
#: Trust region: a small gain from an old model is re-checked with fresh probes
#: while f is above this multiple of the cost threshold.
RECHECK_ABOVE = 2.0


class GradientError(ProprioError, RuntimeError):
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
      (the sensor and logger serve Armijo and trust-region trial searches;
      with noise handling a trial averages several measurements).
    - ``initialise()``: computes g (stored in ``SearchState.gradients``) --
      from the probes, a Broyden-updated or fitted model, or the SPSA pair
      -- the first candidate q_new (bounded by the step bound and the
      limits) and begins the move.
    - ``update()``: RUNNING while moving (and, for Armijo and the trust
      region, while trials are measured and retried); SUCCESS once the robot
      settled at the new base point: ``base_q`` and ``updates`` advance and
      the probes are cleared (a trust-region update that asks for new
      probes instead ends SUCCESS without advancing); FAILURE with
      ``/proprio/abort`` on a fall, a refused target, a failed trial
      measurement or the move watchdog.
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
        self.blackboard = attach_client(
            self,
            write=(
                KEY_SEARCH,
                KEY_COMMANDED,
                KEY_ABORT,
                memory_of.KEY_OPTIMIZER,
                memory_of.KEY_MODELS,
            ),
        )
        self.driver: Driver | None = None
        self.sensor: Sensor | None = None
        self.search_log: SearchLogger | None = None
        self._command: PostureCommand | None = None
        self._error: tuple[str, str] | None = None
        self._phase = "idle"  # "step" | "trial" | "return" | "return_refresh" | "done"
        self._gradient = np.zeros(0)
        self._d0 = np.zeros(0)  # first displacement: -eta g within the step bound
        self._t = 1.0  # fraction of _d0 tried (Armijo shrinks it)
        self._trials = 0
        self._target: dict[str, float] = {}
        # trust region: the model of this update
        self._J = np.zeros((0, 0))
        self._r0 = np.zeros(0)
        self._predicted = 0.0
        self._fresh = False
        self._store: object | None = None
        self._held = HeldRow()  # the trial's log row, until the update judged the trial

    def setup(self, **kwargs: Any) -> None:
        self.driver = require(kwargs, "driver", self.name)
        sensor = kwargs.get("sensor")
        self.sensor = (
            None
            if sensor is None
            else AveragingSensor(sensor, lambda: search_repeats(self.blackboard), self._extra)
        )
        self.search_log = kwargs.get("logger")
        self._store = kwargs.get("store")

    # --- lifecycle -------------------------------------------------------
    def initialise(self) -> None:
        assert self.driver is not None, "setup(driver=...) was not called"
        self._command, self._error, self._trials = None, None, 0
        state = self._state()
        spec = state.spec
        kind = spec.optimizer.kind
        needs_sensor = kind in ("armijo", "trust_region")
        if needs_sensor and self.sensor is None:
            label = "Armijo" if kind == "armijo" else "the trust region"
            self._error = ("internal", f"{self.name}: {label} needs setup(sensor=...)")
            return
        try:
            if kind == "levenberg_marquardt":
                self._d0 = self._lm_update(state)
            elif kind == "trust_region":
                if not self._tr_begin(state):
                    return
            elif kind == "spsa":
                self._gradient = self._spsa_gradient(state)
                a_k, _ = spsa_gains(
                    state.updates,
                    a=spec.optimizer.step,
                    c=spec.perturbation_rad,
                    stability=spec.optimizer.spsa_stability,
                    alpha=spec.optimizer.spsa_alpha,
                    gamma=spec.optimizer.spsa_gamma,
                )
                self._d0 = descent_step(self._gradient, a_k, spec.max_step_rad)
            else:
                self._gradient = central_difference_gradient(state.probes, spec.joints)
                self._adapt_perturbation(state, central=True)
                self._d0 = descent_step(self._gradient, spec.optimizer.step, spec.max_step_rad)
        except GradientError as e:
            self._error = ("internal", str(e))
            return
        state.gradients.append(dict(zip(spec.joints, self._gradient.tolist(), strict=True)))
        self._t = 1.0
        self._phase = "trial" if needs_sensor else "step"
        self._begin(self._candidate(state, self._t))
        self.blackboard.set(KEY_SEARCH, state, overwrite=True)

    def update(self) -> Status:
        if self._error is not None:
            return self._fail(*self._error)
        if self._phase == "done":  # a trust-region update that asked for new probes
            return Status.SUCCESS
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
        if self._phase == "return_refresh":
            state.probes = []
            state.pending = None
            self.blackboard.set(KEY_SEARCH, state, overwrite=True)
            self.feedback_message = "no acceptable trust-region step: new probes next"
            return Status.SUCCESS
        if self._phase == "return":
            if state.spec.optimizer.kind == "armijo":
                state.armijo_failures += 1
                self.feedback_message = "no Armijo trial decreased f: stayed at the base point"
            else:
                self.feedback_message = "no acceptable trust-region step: stayed at the base point"
            self._advance(state, dict(state.base_q))
            state.record_base(state.history[-1], None)
            self.blackboard.set(KEY_SEARCH, state, overwrite=True)
            return Status.SUCCESS
        try:
            if state.spec.optimizer.kind == "trust_region":
                return self._after_tr_trial(state)
            return self._after_trial(state)
        finally:
            self._log_trial()

    def terminate(self, new_status: Status) -> None:
        if self._command is not None and new_status == Status.INVALID:
            self._command.cancel()
        self._command = None

    # --- Levenberg-Marquardt ----------------------------------------------
    def _base_residual(self, state: SearchState) -> np.ndarray:
        if state.base_measurement is not None:
            return evaluate(state.base_measurement, state.spec.objective).residual
        # the midpoint of the probes stands in for r(q)
        return np.mean([np.asarray(p.residual) for p in state.probes if p.kind == "probe"], 0)

    def _lm_update(self, state: SearchState) -> np.ndarray:
        """J (probed, or Broyden-updated when this update has no probes), the LM step."""
        spec = state.spec
        memory = memory_of.current(self.blackboard, state)
        r = self._base_residual(state)
        q = state.base_vector()
        if any(p.kind == "probe" for p in state.probes) or memory.jacobian is None:
            self._gradient = central_difference_gradient(state.probes, spec.joints)
            J = central_difference_jacobian(state.probes, spec.joints)
            self._adapt_perturbation(state, central=True)
            memory.jacobian_age = 0
        elif memory.last_q is None or memory.last_r is None:  # inherited by a warm start
            J = memory.jacobian
            self._gradient = J.T @ r
        else:
            J = broyden_update(memory.jacobian, q - memory.last_q, r - memory.last_r)
            self._gradient = J.T @ r
        memory.jacobian, memory.last_q, memory.last_r = J, q, np.asarray(r, dtype=float)
        memory.jacobian_age += 1
        self._remember(state, memory)
        return self._lm_displacement(state, J, r)

    def _lm_displacement(self, state: SearchState, J: np.ndarray, r: np.ndarray) -> np.ndarray:
        """The damped Gauss-Newton step at the base point, within the step bound."""
        spec = state.spec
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
                i
                for i, j in enumerate(spec.joints)
                if free[i]
                and (
                    (d[i] > 0 and q[i] >= limits[j].upper_rad - LIMIT_MARGIN_RAD)
                    or (d[i] < 0 and q[i] <= limits[j].lower_rad + LIMIT_MARGIN_RAD)
                )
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

    # --- SPSA ----------------------------------------------------------------
    def _spsa_gradient(self, state: SearchState) -> np.ndarray:
        plus = [p for p in state.probes if p.kind == "probe" and p.joint is None and p.sign > 0]
        minus = [p for p in state.probes if p.kind == "probe" and p.joint is None and p.sign < 0]
        if not plus or not minus:
            raise GradientError(
                f"SPSA needs a + and a - all-joint probe, have {len(plus)} + and {len(minus)} -"
            )
        q = state.base_vector()
        p, m = plus[-1], minus[-1]
        d_plus = np.array([p.q[j] for j in state.spec.joints]) - q
        d_minus = np.array([m.q[j] for j in state.spec.joints]) - q
        return spsa_gradient(p.cost, m.cost, d_plus, d_minus)

    # --- trust region --------------------------------------------------------
    def _tr_begin(self, state: SearchState) -> bool:
        """Fit the model, plan the first trial; False when the update ended at once."""
        spec, opt = state.spec, state.spec.optimizer
        memory = memory_of.current(self.blackboard, state)
        q = state.base_vector()
        r = np.asarray(self._base_residual(state), dtype=float)
        if memory.radius is None:
            memory.radius = min(opt.tr_radius, spec.max_step_rad)
        fresh = [
            memory_of.ModelPoint(q=self._vector(state, p.q), r=np.asarray(p.residual, float))
            for p in state.probes
            if p.kind == "probe" and p.search_index is not None
        ]
        self._fresh = bool(fresh)
        state.recheck = False  # the improvement rule judges this update again
        if fresh:
            self._adapt_perturbation(state, central=False)
            memory.refresh = False
            memory.probed = True
            points = fresh
        else:
            points = memory.points
        if fresh or memory.probed_shares is None:
            memory.probed_shares = _load_shares(state.base_measurement)
        if not memory.points or np.max(np.abs(memory.points[-1].q - q)) > 0.0:
            memory.points.append(memory_of.ModelPoint(q=q, r=r))
        memory.points.extend(fresh)
        del memory.points[: -MODEL_POINTS_PER_JOINT * len(spec.joints) - 1]
        self._J = fit_linear_model(q, r, points, scale=memory.radius, prior=memory.jacobian)
        memory.jacobian = self._J
        self._r0 = r
        self._gradient = self._J.T @ r
        self._remember(state, memory)
        state.probes = []
        if not self._tr_plan(state, memory):
            self._tr_give_up(state, memory, moved=False)
            return False
        return True

    def _tr_plan(self, state: SearchState, memory: memory_of.OptimizerState) -> bool:
        """The step of the current model and radius into ``_d0``; False: no decrease left."""
        assert self.driver is not None and memory.radius is not None
        limits = self.driver.joint_limits()
        joints = state.spec.joints
        ball = state.spec.optimizer.tr_norm == "ball"
        lo, hi = step_bounds(
            state.base_vector(),
            np.array([limits[j].lower_rad for j in joints]),
            np.array([limits[j].upper_rad for j in joints]),
            state.spec.max_step_rad if ball else min(memory.radius, state.spec.max_step_rad),
            LIMIT_MARGIN_RAD,
        )
        if ball:
            self._d0 = ball_step(self._J, self._r0, memory.radius, lo, hi)
        else:
            self._d0 = box_step(self._J, self._r0, lo, hi)
        self._t = 1.0
        self._predicted = predicted_decrease(self._J, self._r0, self._d0)
        return self._predicted > MIN_PREDICTED_DECREASE and float(np.max(np.abs(self._d0))) > 0

    def _tr_give_up(
        self, state: SearchState, memory: memory_of.OptimizerState, *, moved: bool
    ) -> None:
        """No acceptable step (or the radius spent): with a model fitted to older
        points, new probes next (the radius back to at least a probe's size);
        with a freshly probed (or inherited) model, stop.

        ``moved``: the robot is at a rejected trial and goes back to the base point.
        """
        assert memory.radius is not None
        stop = self._fresh or memory.refine_only
        if not stop:
            memory.refresh = True
            memory.radius = max(
                memory.radius, min(state.spec.perturbation_rad, state.spec.max_step_rad)
            )
        memory_of.store(self.blackboard, memory)
        if stop:
            self._phase = "return"
            self._begin(dict(state.base_q))
        elif moved:
            self._phase = "return_refresh"
            self._begin(dict(state.base_q))
        else:
            self._phase = "done"
        self.blackboard.set(KEY_SEARCH, state, overwrite=True)

    def _measure_trial(self, state: SearchState) -> SearchSample:
        """Measure the trial posture just reached (one search; MeasureError stops it).

        Its log row is held until the update has judged the trial (:meth:`_log_trial`).
        """
        assert self.driver is not None and self.sensor is not None
        self._held = HeldRow()
        return take_measurement(
            state,
            sensor=self.sensor,
            driver=self.driver,
            logger=self._held,
            kind="trial",
            q_commanded=self._target,
            sign=0,
            max_tilt_rad=self.max_tilt_rad,
            min_support_load_n=self.min_support_load_n,
        )

    def _log_trial(self) -> None:
        """Log the trial just measured, ``accepted`` when the update took it as
        its new base point (the update count moved past the trial's)."""
        row, self._held = self._held.row, HeldRow()
        if row is not None and self.search_log is not None:
            self.search_log.write({**row, "accepted": self._state().updates > row["update"]})

    def _after_tr_trial(self, state: SearchState) -> Status:
        assert self.driver is not None and self.sensor is not None
        opt = state.spec.optimizer
        try:
            sample = self._measure_trial(state)
        except MeasureError as e:
            return self._fail(e.kind, e.reason)
        memory = memory_of.current(self.blackboard, state)
        assert memory.radius is not None
        self._trials += 1
        q0 = state.base_vector()
        qt = self._vector(state, self._target)
        rt = np.asarray(sample.breakdown.residual, dtype=float)
        memory.points.append(memory_of.ModelPoint(q=qt, r=rt))
        rho = (state.history[-1] - sample.cost) / self._predicted
        spec = state.spec
        if spec.optimizer.tr_norm == "ball":
            size = float(np.linalg.norm(qt - q0))
            r_max = spec.max_step_rad * float(np.sqrt(len(spec.joints)))
        else:
            size, r_max = float(np.max(np.abs(qt - q0))), spec.max_step_rad
        memory.radius = update_radius(memory.radius, rho, size, r_max=r_max)
        if rho >= opt.tr_accept:
            memory.forced = 0
            self._advance(state, self._target)
            state.record_base(sample.cost, sample.measurement)
            self._remember(state, memory)
            self.feedback_message = (
                f"trust region: accepted rho = {rho:.3g}, radius {memory.radius:.4g} "
                f"({self._trials} trial(s))"
            )
            shares = _load_shares(sample.measurement)
            if (
                not memory.refine_only
                and memory.transferred
                and not memory.probed
                and near_goals(state, opt.tr_warm_refine_mm)
            ):
                # a warm step whose inherited model brought it near its goals
                # refines from here, as one that started there does
                memory.refine_only = True
                self.feedback_message += "; near the goals: refining"
            if memory.refine_only:
                pass  # a warm step near its goals only refines: no fresh probes
            elif (
                memory.probed_shares is not None
                and shares is not None
                and contact_changed(memory.probed_shares, shares, opt.tr_contact_refresh)
            ):
                # the old points describe another contact state: probe here afresh
                memory.refresh = True
                memory.points = [memory_of.ModelPoint(q=qt, r=rt)]
                self.feedback_message += "; contact changed: new probes next"
            elif (
                not self._fresh
                and len(state.history) >= 2
                and abs(state.history[-2] - state.history[-1]) < spec.convergence.min_improvement
                and state.history[-1] > RECHECK_ABOVE * spec.convergence.cost_threshold
            ):
                # little gained from an old model, still far from the goal: fresh
                # probes before the improvement rule stops the search
                memory.refresh = True
                self.feedback_message += "; small gain from an old model: new probes next"
            if memory.refresh:
                memory.radius = max(memory.radius, min(spec.perturbation_rad, spec.max_step_rad))
                state.recheck = True
                memory_of.store(self.blackboard, memory)
            self.blackboard.set(KEY_SEARCH, state, overwrite=True)
            return Status.SUCCESS
        # rejected: the trial is a new point of the model; refit and try a shorter step
        self._J = fit_linear_model(q0, self._r0, memory.points, scale=memory.radius, prior=self._J)
        memory.jacobian = self._J
        self._remember(state, memory)
        if (
            self._trials < opt.tr_max_trials
            and memory.radius >= opt.tr_min_radius
            and self._tr_plan(state, memory)
        ):
            self._begin(self._candidate(state, 1.0))
        elif self._fresh and memory.forced < opt.tr_forced_steps:
            # a fresh model found no decrease: take its last (shortest) trial anyway,
            # where the robot is, and probe afresh there (friction and contact make
            # some objectives reachable only through a worse posture).  The
            # improvement rule waits for those probes: a forced step is not an
            # improvement step, and a small change across it once ended searches
            # at the worse posture, before the probes it was taken for.
            memory.forced += 1
            memory.refresh = True
            state.recheck = True
            memory.radius = max(
                memory.radius, min(state.spec.perturbation_rad, state.spec.max_step_rad)
            )
            self._advance(state, self._target)
            state.record_base(sample.cost, sample.measurement)
            self._remember(state, memory)
            self.blackboard.set(KEY_SEARCH, state, overwrite=True)
            self.feedback_message = f"trust region: forced step {memory.forced} (rho = {rho:.3g})"
            return Status.SUCCESS
        else:
            self._tr_give_up(state, memory, moved=True)
        self.blackboard.set(KEY_SEARCH, state, overwrite=True)
        if self._error is not None:
            return self._fail(*self._error)
        return Status.SUCCESS if self._phase == "done" else Status.RUNNING

    # --- noise -----------------------------------------------------------------
    def _adapt_perturbation(self, state: SearchState, *, central: bool) -> None:
        """Raise the perturbation of joints whose finite difference drowns in the noise."""
        noise = state.spec.optimizer.noise_handling
        if noise is None:
            return
        memory = memory_of.current(self.blackboard, state)
        if memory.sigma is None:
            return
        base_r = None if central else np.asarray(self._base_residual(state), dtype=float)
        for j in state.spec.joints:
            h = perturbation_of(self.blackboard, state, j)
            if central:
                try:
                    p, m = _probe_pair(state.probes, j)
                except GradientError:
                    continue
                span = p.delta_rad - m.delta_rad
                diff = np.asarray(p.residual, float) - np.asarray(m.residual, float)
                full = 2.0 * h
            else:
                ps = [x for x in state.probes if x.kind == "probe" and x.joint == j]
                if not ps or base_r is None:
                    continue
                span = abs(ps[-1].delta_rad)
                diff = np.asarray(ps[-1].residual, float) - base_r
                full = h
            if span < MIN_DIFFERENCE_SPAN_RAD:
                continue
            signal = float(np.linalg.norm(diff)) * full / abs(span)
            memory.perturbation[j] = perturbation_for(
                h,
                signal,
                sigma=memory.sigma,
                repeats=memory.repeats,
                k=noise.k,
                h_max=state.spec.max_step_rad,
            )
        memory_of.store(self.blackboard, memory)

    def _remember(self, state: SearchState, memory: memory_of.OptimizerState) -> None:
        """Store ``memory``, and its model for later warm starts (``/proprio/models``)."""
        memory_of.store(self.blackboard, memory)
        if memory.jacobian is None:
            return
        memory_of.store_model(
            self.blackboard, state.name, StoredModel.of(state.spec, memory.jacobian, self._store)
        )

    def _extra(self, n: int) -> None:
        state = self._state()
        memory = memory_of.current(self.blackboard, state)
        memory.extra_measurements += n
        memory_of.store(self.blackboard, memory)

    # --- helpers ---------------------------------------------------------
    @staticmethod
    def _vector(state: SearchState, q: dict[str, float]) -> np.ndarray:
        return np.array([q[j] for j in state.spec.joints], dtype=float)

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
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        self._target = targets
        try:
            self._command = start_posture_command(
                self.blackboard,
                self.driver,
                targets,
                coupled=state.spec.coupled,
                max_speed_rad_s=self.max_speed_rad_s,
                timeout_s=self.timeout_s,
            )
        except JointLimitError as e:
            self._error = ("joint_limit", str(e))
            return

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
            sample = self._measure_trial(state)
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


def _load_shares(measurement: Any) -> dict[str, float] | None:
    """Each shoe's share of the measured GRF, or None without a usable total."""
    if measurement is None:
        return None
    total = float(measurement.grf_n)
    if not np.isfinite(total) or total <= 0.0:
        return None
    return {str(side): float(f) / total for side, f in measurement.grf_side_n.items()}
