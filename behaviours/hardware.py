"""HardwareChange: the pause in which the rig's hardware changes (MFSC phase 2)."""

from __future__ import annotations

from typing import Any

import py_trees
from py_trees.common import Status

from proprio.behaviours.blackboard import KEY_ABORT, attach_client, write_abort
from proprio.behaviours.collaborators import require
from proprio.contracts import Driver, DriverError

__all__ = ["HardwareChange"]


class HardwareChange(py_trees.behaviour.Behaviour):
    """Tell the driver the hardware changes now (``driver.hardware_change``).

    The simulator applies its drift/payload options; a real robot asks the
    operator and returns once they confirm (the call blocks for that time:
    nothing else may run meanwhile, so blocking is the intended behaviour).

    Lifecycle:

    - ``setup(driver=...)``: keeps the driver.
    - ``initialise()``: nothing.
    - ``update()``: one tick; SUCCESS once the driver returned, FAILURE
      (abort kind "hardware_change") when it raised a DriverError.
    - ``terminate()``: nothing.
    """

    def __init__(self, description: str, name: str | None = None):
        super().__init__(name=name or "HardwareChange")
        self.description = description
        self.blackboard = attach_client(self, write=(KEY_ABORT,))
        self.driver: Driver | None = None

    def setup(self, **kwargs: Any) -> None:
        self.driver = require(kwargs, "driver", self.name)

    def update(self) -> Status:
        assert self.driver is not None, "setup(driver=...) was not called"
        try:
            self.driver.hardware_change(self.description)
        except DriverError as e:
            write_abort(
                self.blackboard,
                kind="hardware_change",
                reason=str(e),
                leaf=self.name,
                t=self.driver.now(),
            )
            return Status.FAILURE
        self.feedback_message = self.description
        return Status.SUCCESS
