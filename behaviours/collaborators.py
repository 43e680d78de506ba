"""The objects a tree is given at setup, and how leaves pick them up.

``tree.setup(driver=..., sensor=..., store=..., logger=...)`` hands the same
keyword arguments to every behaviour's ``setup(**kwargs)`` (the py_trees
idiom); each leaf takes what it needs with :func:`require` (or
``kwargs.get`` for optional ones) and ignores the rest.

- ``driver``: a :class:`proprio.contracts.Driver` (joint names, limits, moves, IMU,
  driver time).
- ``sensor``: a :class:`Sensor`, anything with ``measure(base_side)``
  (``proprio.sensing.sensor.RigSensor`` on a rig, a fake in tests).
- ``store``: a :class:`proprio.behaviours.store.TrajectoryStore`.
- ``logger``: a :class:`SearchLogger` (``proprio.behaviours.store.SearchLog``) or None.
- ``replan``: a :data:`proprio.behaviours.parameters.Replanner` (resolves the task
  again with values measured during the run); only plans that measure
  parameters at a transition need it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

from proprio.contracts import Side
from proprio.errors import ProprioError
from proprio.sensing.measurement import Measurement

__all__ = ["MissingCollaboratorError", "SearchLogger", "Sensor", "require"]


@runtime_checkable
class Sensor(Protocol):
    """Measures the robot in the floating base of ``base_side``."""

    def measure(self, base_side: Side) -> Measurement: ...


@runtime_checkable
class SearchLogger(Protocol):
    """Takes one JSON-able row per search."""

    def write(self, row: Mapping[str, Any]) -> None: ...


class MissingCollaboratorError(ProprioError, TypeError):
    """``setup()`` was not given an object a behaviour needs."""


def require(kwargs: Mapping[str, Any], key: str, owner: str) -> Any:
    """``kwargs[key]``, or MissingCollaboratorError naming the behaviour."""
    value = kwargs.get(key)
    if value is None:
        raise MissingCollaboratorError(
            f"behaviour {owner!r} needs setup({key}=...); got keys {sorted(kwargs)}"
        )
    return value
