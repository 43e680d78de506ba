"""Sweeps: one task over many worlds and seeds, each run a Ray task.

- :mod:`proprio.sweep.grid`: seeds and ``--set`` grids, checked before anything runs;
- :mod:`proprio.sweep.bundle`: the task's files as data, for workers that have
  only the installed package;
- :mod:`proprio.sweep.worker`: one run, as a worker executes it;
- :mod:`proprio.sweep.runner`: reuse, scheduling on Ray, timeouts, Ctrl-C;
- :mod:`proprio.sweep.report`: the progress bar and the table;
- :mod:`proprio.sweep.command`: ``proprio sweep``.

Importing this package imports neither Ray nor the simulator.
"""

from proprio.sweep.bundle import TaskBundle
from proprio.sweep.grid import Condition, GridError
from proprio.sweep.runner import RunResult, RunSpec, SweepError, SweepOutcome, run_sweep

__all__ = [
    "Condition",
    "GridError",
    "RunResult",
    "RunSpec",
    "SweepError",
    "SweepOutcome",
    "TaskBundle",
    "run_sweep",
]
