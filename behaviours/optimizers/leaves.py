"""The leaves the new optimizers add to an update (and to a transition's start).

- :class:`NeedProbes`: the condition guarding the probe sequence.  SUCCESS
  when this update must measure the Jacobian (or the trust-region model) by
  probes, FAILURE when the remembered one is used (Broyden / model update).
  The builder puts it under an Inverter as the first child of a Selector
  whose second child is the probe sequence, so a "no" skips the probes and a
  failing probe still fails the update.
- :class:`EstimateNoise`: after the first base measurement, measures the
  same posture ``noise.samples - 1`` more times, estimates the residual noise
  and chooses how many measurements each search averages; the base cost
  becomes the mean of all those measurements.
- :class:`AveragingMeasure`: :class:`~proprio.behaviours.measure.Measure` whose
  measurement is the mean of as many measurements of the settled posture as
  the noise estimate asks for (one search: no move between them).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status

from proprio.behaviours.blackboard import (
    KEY_ABORT,
    KEY_SEARCH,
    SearchState,
    attach_client,
    read_optional,
    write_abort,
)
from proprio.behaviours.collaborators import Sensor, require
from proprio.behaviours.cost import CostUndefinedError, evaluate
from proprio.behaviours.measure import Measure, read_for_cost
from proprio.behaviours.optimizers import optimizer_for
from proprio.behaviours.optimizers import state as memory_of
from proprio.behaviours.optimizers.base import UpdateContext
from proprio.behaviours.optimizers.noise import (
    AveragingSensor,
    average_measurements,
    repeats_for,
    residual_noise,
)
from proprio.behaviours.optimizers.warm import inherited_jacobian
from proprio.behaviours.safety import (
    FALL_TILT_RAD,
    MIN_SUPPORT_LOAD_N,
    SafetyAbort,
    check_measurement,
)
from proprio.contracts import Driver
from proprio.sensing.measurement import SensingError
from proprio.tasks.plan import MirrorRule

__all__ = [
    "AveragingMeasure",
    "EstimateNoise",
    "NeedProbes",
    "search_repeats",
]


def search_repeats(client: py_trees.blackboard.Client) -> int:
    """Measurements per search for the current transition (1 without noise handling)."""
    state: SearchState | None = read_optional(client, KEY_SEARCH, None)
    if state is None or state.spec.optimizer.noise_handling is None:
        return 1
    return memory_of.current(client, state).repeats


class NeedProbes(py_trees.behaviour.Behaviour):
    """SUCCESS when this update measures its probes, FAILURE when the optimizer's
    remembered model serves (see the module docstring).

    The optimizer decides (``needs_probes``): Levenberg-Marquardt with
    ``jacobian_refresh`` when J is missing, old or its Broyden step raised
    f; the trust region when it has no model yet or the model asked for a
    refresh (no acceptable step from it).

    A warm-started transition (``start_from``) first looks for the model of
    its source in ``/proprio/models`` and, when it maps
    (:func:`~proprio.behaviours.optimizers.warm.transfer_jacobian`, mirrored with
    ``rule`` when the step is a mirror), starts from it instead of probing;
    the rules above then decide as for any remembered model (a warm step
    that refines well never probes, one that started far off may).  The
    trust region marks an inherited model ``refine_only`` when the start is
    within ``warm_refine_mm`` of the CoP and foot goals: the update then
    never asks for fresh probes.

    Lifecycle: ``setup(store=None)`` keeps the trajectory store (whose
    solutions the stored models belong to); ``update()`` one tick, no move.
    """

    def __init__(self, name: str = "NeedProbes?", *, rule: MirrorRule | None = None):
        super().__init__(name=name)
        self.rule = rule if rule is not None else MirrorRule()
        self.blackboard = attach_client(
            self, read=(KEY_SEARCH, memory_of.KEY_MODELS), write=(memory_of.KEY_OPTIMIZER,)
        )
        self.store: object | None = None

    def setup(self, **kwargs: Any) -> None:
        self.store = kwargs.get("store")

    def update(self) -> Status:
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        ctx = UpdateContext(state, memory_of.current(self.blackboard, state), limits={})
        optimizer = optimizer_for(state.spec)
        if not ctx.memory.warm_checked:
            ctx.memory.warm_checked = True
            self._inherit(ctx, optimizer)
            memory_of.store(self.blackboard, ctx.memory)
        need, why = optimizer.needs_probes(ctx)
        self.feedback_message = why
        return Status.SUCCESS if need else Status.FAILURE

    def _inherit(self, ctx: UpdateContext, optimizer: Any) -> None:
        memory = ctx.memory
        if memory.jacobian is not None:
            return
        models = read_optional(self.blackboard, memory_of.KEY_MODELS, {})
        J = inherited_jacobian(models, ctx.spec, rule=self.rule, store=self.store)
        if J is None:
            return
        memory.jacobian, memory.transferred = J, True
        optimizer.inherit(ctx)


class EstimateNoise(py_trees.behaviour.Behaviour):
    """Measure the start posture again, estimate the noise, choose the repeats.

    Lifecycle:

    - ``setup(driver=..., sensor=...)``: keeps the collaborators.
    - ``update()``: one tick.  Takes ``samples - 1`` measurements (no move;
      each checked like a search), sigma = :func:`residual_noise` of them
      and the base measurement, ``repeats`` = :func:`repeats_for`; the base
      cost and measurement become their mean.  SUCCESS; FAILURE with
      ``/proprio/abort`` when a measurement fails its checks.  Without noise
      handling in the spec: SUCCESS at once.
    """

    def __init__(
        self,
        name: str = "EstimateNoise",
        *,
        max_tilt_rad: float = FALL_TILT_RAD,
        min_support_load_n: float = MIN_SUPPORT_LOAD_N,
    ):
        super().__init__(name=name)
        self.max_tilt_rad, self.min_support_load_n = max_tilt_rad, min_support_load_n
        self.blackboard = attach_client(
            self, write=(KEY_SEARCH, memory_of.KEY_OPTIMIZER, KEY_ABORT)
        )
        self.driver: Driver | None = None
        self.sensor: Sensor | None = None

    def setup(self, **kwargs: Any) -> None:
        self.driver = require(kwargs, "driver", self.name)
        self.sensor = require(kwargs, "sensor", self.name)

    def update(self) -> Status:
        assert self.driver is not None and self.sensor is not None, "setup() was not called"
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        noise = state.spec.optimizer.noise_handling
        if noise is None:
            return Status.SUCCESS
        if state.base_measurement is None:
            raise RuntimeError(f"{self.name}: no base measurement to repeat")
        objective = state.spec.objective
        ms = [state.base_measurement]
        try:
            for _ in range(max(noise.samples, 2) - 1):
                m, imu = read_for_cost(self.sensor, self.driver, objective)
                check_measurement(
                    m,
                    imu,
                    objective.base_side,
                    max_tilt_rad=self.max_tilt_rad,
                    min_support_load_n=self.min_support_load_n,
                )
                ms.append(m)
            residuals = [evaluate(m, objective).residual for m in ms]
        except SafetyAbort as e:
            return self._fail(state, e.kind, e.reason)
        except CostUndefinedError as e:
            return self._fail(state, "cost", str(e))
        except SensingError as e:
            return self._fail(state, "sensing", str(e))
        memory = memory_of.current(self.blackboard, state)
        memory.sigma = residual_noise(residuals)
        memory.repeats = repeats_for(
            memory.sigma,
            cost_threshold=state.spec.convergence.cost_threshold,
            cost_fraction=noise.cost_fraction,
            max_repeats=noise.max_repeats,
        )
        memory.extra_measurements += len(ms) - 1
        mean = average_measurements(ms)
        state.base_measurement = mean
        state.history[-1] = evaluate(mean, objective).cost
        memory_of.store(self.blackboard, memory)
        self.blackboard.set(KEY_SEARCH, state, overwrite=True)
        spread = float(np.std([0.5 * r @ r for r in residuals]))
        self.feedback_message = (
            f"sigma {memory.sigma:.3g} (cost spread {spread:.3g}): "
            f"{memory.repeats} measurement(s) per search"
        )
        return Status.SUCCESS

    def _fail(self, state: SearchState, kind: str, reason: str) -> Status:
        write_abort(
            self.blackboard,
            kind=kind,
            reason=reason,
            leaf=self.name,
            transition=state.name,
            t=self.driver.now() if self.driver is not None else None,
        )
        self.feedback_message = f"{kind}: {reason}"
        return Status.FAILURE


class AveragingMeasure(Measure):
    """:class:`Measure` averaging :func:`search_repeats` measurements per search."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.blackboard.register_key(
            key=memory_of.KEY_OPTIMIZER, access=py_trees.common.Access.WRITE
        )

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.sensor = AveragingSensor(
            self.sensor, lambda: search_repeats(self.blackboard), self._count_extra
        )

    def _count_extra(self, n: int) -> None:
        state: SearchState = self.blackboard.get(KEY_SEARCH)
        memory = memory_of.current(self.blackboard, state)
        memory.extra_measurements += n
        memory_of.store(self.blackboard, memory)
