"""InitRun (reset the run's blackboard keys) and ticking a tree to the end."""

from __future__ import annotations

from collections.abc import Callable

import py_trees
from py_trees.common import Status

from proprio.behaviours.blackboard import (
    KEY_ABORT,
    KEY_COMMANDED,
    KEY_REPLANNED,
    KEY_RESULTS,
    attach_client,
)
from proprio.errors import ProprioError

__all__ = ["DEFAULT_MAX_TICKS", "InitRun", "TickBudgetExceededError", "run_until_done"]

#: Tick budget of :func:`run_until_done` (a whole walk needs a few thousand).
DEFAULT_MAX_TICKS = 1_000_000


class InitRun(py_trees.behaviour.Behaviour):
    """Reset ``/proprio/commanded`` ({}), ``/proprio/results`` ([]),
    ``/proprio/replanned`` ({}) and ``/proprio/abort`` (None) at the start of
    a run.

    Lifecycle: ``setup()`` nothing; ``initialise()`` nothing; ``update()``
    one tick, writes the keys, SUCCESS; ``terminate()`` nothing.
    """

    def __init__(self, name: str = "InitRun"):
        super().__init__(name=name)
        self.blackboard = attach_client(
            self, write=(KEY_COMMANDED, KEY_RESULTS, KEY_REPLANNED, KEY_ABORT)
        )

    def update(self) -> Status:
        self.blackboard.set(KEY_COMMANDED, {}, overwrite=True)
        self.blackboard.set(KEY_RESULTS, [], overwrite=True)
        self.blackboard.set(KEY_REPLANNED, {}, overwrite=True)
        self.blackboard.set(KEY_ABORT, None, overwrite=True)
        return Status.SUCCESS


class TickBudgetExceededError(ProprioError, RuntimeError):
    """The tree was still RUNNING after the allowed number of ticks."""


def run_until_done(
    tree: py_trees.trees.BehaviourTree,
    *,
    max_ticks: int = DEFAULT_MAX_TICKS,
    post_tick: Callable[[py_trees.trees.BehaviourTree], None] | None = None,
) -> Status:
    """Tick ``tree`` until its root is no longer RUNNING; returns the final status.

    Each tick advances the robot by one ``Move.poll()`` (or one measurement);
    the tree never sleeps, the driver's poll paces it.
    """
    for _ in range(max_ticks):
        tree.tick(post_tick_handler=post_tick)
        if tree.root.status in (Status.SUCCESS, Status.FAILURE):
            return tree.root.status
    raise TickBudgetExceededError(f"tree still {tree.root.status} after {max_ticks} ticks")
