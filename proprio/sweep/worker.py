"""One run of a sweep, as a worker executes it.

:func:`execute_run` is what each Ray task calls.  It takes everything the run
needs as data (the task's files, the driver options), runs ``proprio run``'s
code (:func:`proprio.runner.run_task`) in a scratch folder of its own, and
returns the run directory's files as bytes.  It reads no file but the ones
it wrote and those of the installed package, so a worker on another machine
needs only the package; the machine that started the sweep stores the
files under ``DIR``.

An exception inside the run (a world the driver refuses, a fault) is caught
and returned as the run's reason, next to whatever files the run had
written; the sweep goes on with the other runs.
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
import traceback
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["RUN_FOLDER", "TASK_FOLDER", "RunWorker", "execute_run", "read_tree"]

#: Inside a worker's scratch folder: the task's files, and the run directory.
TASK_FOLDER = "task"
RUN_FOLDER = "run"


def read_tree(directory: Path) -> dict[str, bytes]:
    """Every file under ``directory``: relative POSIX path -> contents."""
    directory = Path(directory)
    if not directory.is_dir():
        return {}
    return {
        p.relative_to(directory).as_posix(): p.read_bytes()
        for p in sorted(directory.rglob("*"))
        if p.is_file()
    }


def _reason(exc: BaseException) -> str:
    """The exception as one line: a user error's own sentence, else its type and place."""
    from proprio.errors import UserError

    if isinstance(exc, UserError):
        return str(exc)
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {exc}{where}"


def execute_run(payload: Mapping[str, Any]) -> dict[str, Any]:
    """Run one sweep run and return ``{"error", "files", "node", "wall_s"}``.

    ``payload``: ``files`` (bundle path -> text), ``root`` (the task file in
    it), ``driver`` and ``options`` (driver options as strings), ``env``
    (environment variables to set when unset, e.g. ``MUJOCO_GL``).
    ``error`` is None when :func:`~proprio.runner.run_task` returned (the run
    completed or stopped: its ``summary.json`` says which), else the reason.
    """
    import py_trees

    from proprio.runner import run_task
    from proprio.sweep.bundle import TaskBundle

    # one process runs many runs, one after another: none sees another's keys
    py_trees.blackboard.Blackboard.clear()
    for key, value in (payload.get("env") or {}).items():
        os.environ.setdefault(key, value)
    t0 = time.perf_counter()
    error: str | None = None
    with tempfile.TemporaryDirectory(prefix="proprio-sweep-run-") as tmp:
        scratch = Path(tmp)
        bundle = TaskBundle(root=payload["root"], files=payload["files"], source=payload["root"])
        bundle.write(scratch / TASK_FOLDER)
        out = scratch / RUN_FOLDER
        cwd = os.getcwd()
        # relative to the scratch folder, the run's summary names its task
        # "task/<file>", as the sweep directory keeps it
        os.chdir(scratch)
        try:
            run_task(
                f"{TASK_FOLDER}/{payload['root']}",
                driver_name=payload.get("driver", "sim"),
                driver_options=dict(payload.get("options") or {}),
                out_dir=out,
                quiet=True,
            )
        except KeyboardInterrupt:
            error = "interrupted"
        except Exception as exc:  # noqa: BLE001 - every failure is this run's reason
            error = _reason(exc)
        finally:
            os.chdir(cwd)
        files = read_tree(out)
    return {
        "error": error,
        "files": files,
        "node": platform.node(),
        "wall_s": time.perf_counter() - t0,
    }


class RunWorker:
    """A worker process of a sweep (a Ray actor): warmed up once, then one run at a time.

    ``env``: environment variables to set where the worker has none (the
    sweep forwards its ``MUJOCO_GL``).

    :meth:`ready` imports what every run needs, so that a run's time (and its
    ``--run-timeout``) starts when the run does, not when the process does.
    """

    def __init__(self, env: Mapping[str, str] | None = None) -> None:
        # before anything imports the simulator, which reads e.g. MUJOCO_GL once
        for key, value in (env or {}).items():
            os.environ.setdefault(key, value)

    def ready(self) -> str:
        """Import the runner and the simulator; returns the machine's name."""
        import proprio.drivers.sim.driver  # noqa: F401 - the import is the warm-up
        import proprio.runner  # noqa: F401

        return platform.node()

    def run(self, payload: Mapping[str, Any]) -> dict[str, Any]:
        """:func:`execute_run`."""
        return execute_run(payload)
