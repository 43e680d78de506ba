"""MeasureParameters: measure, as a transition starts, what its targets depend on.

A task parameter ``{measure: half_foot_spacing, at: cal_start, nominal: ...}``
is measured when transition ``cal_start`` starts, not when the run starts.
Why: in a composed task the stance a later part starts from is where the
earlier part left the feet.  The shoe calibration after the simulated
single-support walk (seed 0) started with the shoes 124.6 mm apart, not the
112.9 mm measured at the start of the run; its CoP path, centred on the old
spacing, left one load cell almost unloaded and the fit refused the data.

The data flow stays one-way: the sensor and the driver's inertial unit give
the quantities (:func:`measure_quantities`, also what the runner measures
at start), the ``replan`` collaborator resolves the task again with them
(the runner's: :func:`proprio.tasks.loader.resolve`, every value check included),
and the re-resolved transitions go to ``/proprio/replanned``, where
:class:`~proprio.behaviours.objective.SetObjective` takes its spec from.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import py_trees
from py_trees.common import Status

from proprio.behaviours.blackboard import KEY_ABORT, KEY_REPLANNED, attach_client, write_abort
from proprio.behaviours.collaborators import require
from proprio.errors import ProprioError
from proprio.sensing.measurement import SensingError
from proprio.tasks.errors import TaskError
from proprio.tasks.loader import measured_key
from proprio.tasks.plan import Plan, TransitionSpec

__all__ = [
    "MeasureParameters",
    "ReplanError",
    "Replanner",
    "measure_quantities",
    "structure_of",
]

#: Resolves the task again with the measured values it is given
#: (``measured_key`` -> value) and returns the new plan; raises TaskError.
Replanner = Callable[[Mapping[str, float]], Plan]


class ReplanError(ProprioError, RuntimeError):
    """The re-resolved plan changed what the tree was built from (joints, optimizer...)."""


def measure_quantities(
    sensor: Any, quantities: Sequence[str] | frozenset[str], driver: Any | None = None
) -> dict[str, float]:
    """Measure, standing still, the named quantities.

    ``foot_spacing`` is the lateral distance between the shoe centres in the
    right foot's floating base; ``half_foot_spacing`` is half of it;
    ``torso_roll`` and ``torso_pitch`` are the inertial unit's tilt (rad,
    needs ``driver``).  Every asked quantity is in the result, with the
    spacing's other form beside it.
    """
    wanted = set(quantities)
    if not wanted:
        return {}
    out: dict[str, float] = {}
    if wanted & {"foot_spacing", "half_foot_spacing"}:
        m = sensor.measure("right")
        spacing = float(abs(m.feet_base["left"][1]))
        out.update(foot_spacing=spacing, half_foot_spacing=spacing / 2.0)
    if wanted & {"torso_roll", "torso_pitch"}:
        if driver is None:
            raise ValueError("measuring the torso tilt needs the driver's inertial unit")
        imu = driver.read_imu()
        out.update(torso_roll=float(imu.roll_rad), torso_pitch=float(imu.pitch_rad))
    return out


def structure_of(spec: TransitionSpec) -> tuple[object, ...]:
    """What the subtree of ``spec`` was built from: it may not change on replanning."""
    from proprio.behaviours.optimizers import optimizer_for

    opt = spec.optimizer
    optimizer = optimizer_for(spec)
    return (
        spec.name,
        spec.joints,
        spec.coupled,
        spec.start_from,
        spec.mirror,
        spec.warm_start,
        opt.kind,
        optimizer.probes(spec),
        optimizer.guarded(spec),
        opt.noise_handling is not None,
    )


class MeasureParameters(py_trees.behaviour.Behaviour):
    """Measure ``quantities`` before transition ``at`` and replan with them.

    Lifecycle:

    - ``setup(sensor=..., driver=..., replan=...)``: keeps the collaborators.
    - ``initialise()``: nothing.
    - ``update()``: one tick.  Measures, calls ``replan`` with the values
      (keys ``QUANTITY@AT``), and writes every re-resolved transition to
      ``/proprio/replanned`` (name -> spec; SUCCESS).  FAILURE, with
      ``/proprio/abort`` kind "parameters", when the measurement fails, a
      target is no longer valid with the new values (the TaskError names
      file, path and value), or the new plan would need another tree.
      Nothing has moved in this leaf, so a failure stops the robot where it
      stands, with what was solved already on disk.
    - ``terminate()``: nothing.
    """

    def __init__(self, at: str, quantities: Sequence[str], name: str | None = None):
        super().__init__(name=name or f"Measure {', '.join(quantities)} at {at}")
        self.at = at
        self.quantities = tuple(quantities)
        self.blackboard = attach_client(self, write=(KEY_REPLANNED, KEY_ABORT))
        self.sensor: Any = None
        self.driver: Any = None
        self.replan: Replanner | None = None
        #: what the tree was built from, for the structure check
        self._built: dict[str, tuple[object, ...]] = {}

    def setup(self, **kwargs: Any) -> None:
        self.sensor = require(kwargs, "sensor", self.name)
        self.driver = require(kwargs, "driver", self.name)
        self.replan = require(kwargs, "replan", self.name)

    def expect(self, specs: Sequence[TransitionSpec]) -> None:
        """The transitions the tree was built with (the builder calls this)."""
        self._built = {s.name: structure_of(s) for s in specs}

    def update(self) -> Status:
        assert self.replan is not None, "setup(replan=...) was not called"
        try:
            values = measure_quantities(self.sensor, self.quantities, self.driver)
            measured = {measured_key(q, self.at): v for q, v in values.items()}
            plan = self.replan(measured)
            specs = {t.name: t for t in plan.transitions}
            changed = [
                n
                for n, shape in self._built.items()
                if n in specs and structure_of(specs[n]) != shape
            ]
            if changed:
                raise ReplanError(
                    f"with the values measured at {self.at!r} the transitions {changed} "
                    "would search other joints or with another optimizer; only targets may "
                    "depend on a parameter measured during the run"
                )
        except (SensingError, TaskError, ReplanError) as e:
            write_abort(
                self.blackboard,
                kind="parameters",
                reason=str(e),
                leaf=self.name,
                transition=self.at,
                t=self.driver.now(),
            )
            self.feedback_message = str(e)
            return Status.FAILURE
        self.blackboard.set(KEY_REPLANNED, specs, overwrite=True)
        shown = ", ".join(f"{k} = {v:.4g}" for k, v in sorted(measured.items()))
        self.feedback_message = shown
        return Status.SUCCESS
