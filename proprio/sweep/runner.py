"""Run many ``proprio run``\\ s on Ray, keep every finished one, continue where a sweep stopped.

:func:`run_sweep` takes a list of :class:`RunSpec` (a task, driver options,
the run's directory under the sweep's) and:

1. looks at what ``DIR`` already holds (a directory with files must be a
   sweep's, with its ``sweep.json``): a run directory whose
   ``sweep_run.json`` names the same task and options and says it finished
   (completed, or stopped by the robot's own safety, e.g. a fall) is reused;
   one that failed, timed out or was interrupted is run again; anything
   else (another task's run, files that are not a sweep's) stops the sweep
   before a worker starts, and nothing is overwritten;
2. starts a local Ray with ``workers`` CPUs, or connects to the cluster at
   ``address`` (an already connected Ray is used as it is), starts
   ``workers`` worker actors (:class:`proprio.sweep.worker.RunWorker`, one
   CPU each, warmed up by importing the runner and the simulator) and hands
   each idle one the next run, one Ray task per run;
3. stores each run as it returns: its files go into a staging folder that
   is renamed into place, so a run directory is either whole or absent;
   ``DIR/sweep.json`` is rewritten after every run;
4. a run past ``run_timeout_s`` (counted from when a warm worker took it)
   is stopped with its worker, reported as timed out, and a new worker takes
   the worker's place; a worker that dies fails its run the same way;
   Ctrl-C stops every worker, keeps every finished run and returns.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from proprio.errors import UserError
from proprio.sweep.bundle import TaskBundle
from proprio.sweep.grid import DEFAULT_CONDITION, SEED_OPTION

__all__ = [
    "FINISHED",
    "MARKER_FILE",
    "SWEEP_FILE",
    "TASK_STORE",
    "RunResult",
    "RunSpec",
    "SweepError",
    "SweepOutcome",
    "classify",
    "run_sweep",
]

#: In every run directory: what the run was (task, options) and how it ended.
MARKER_FILE = "sweep_run.json"
#: In the sweep directory: the engine, the grid and one entry per run.
SWEEP_FILE = "sweep.json"
#: In the sweep directory: the task files the runs ran, one folder per task digest.
TASK_STORE = "task"
#: Where run files are assembled before they are renamed into place.
STAGING = ".staging"
#: Statuses of a run that are results (reused by the next call).
FINISHED = ("completed", "stopped")
#: A local Ray's object store: the runs' files pass through it (a walk's are a few MB).
LOCAL_OBJECT_STORE_BYTES = 256 * 1024 * 1024
#: How often the loop wakes to check timeouts and redraw the progress (s).
POLL_S = 0.5
#: Environment variables a worker inherits from the sweep when it has none.
FORWARDED_ENV = ("MUJOCO_GL",)


class SweepError(UserError, RuntimeError):
    """A sweep that cannot start as asked (the message says why and what to do)."""


@dataclass(frozen=True)
class RunSpec:
    """One run: a task, driver options (strings, the seed among them), a directory.

    ``path`` is the run directory relative to the sweep's (POSIX, no ``..``).
    """

    path: str
    bundle: TaskBundle
    options: Mapping[str, str] = field(default_factory=dict)
    condition: str = DEFAULT_CONDITION
    seed: int | None = None
    driver: str = "sim"

    def identity(self) -> dict[str, Any]:
        """What makes two runs the same run: the task's files, the driver, its options."""
        return {
            "task_sha1": self.bundle.digest,
            "driver": self.driver,
            "options": {k: str(v) for k, v in sorted(self.options.items())},
        }


@dataclass
class RunResult:
    """How one run of a sweep ended (``pending`` until it ran)."""

    spec: RunSpec
    status: str = "pending"
    reason: str | None = None
    summary: dict[str, Any] | None = None
    reused: bool = False
    wall_s: float | None = None
    node: str | None = None

    @property
    def finished(self) -> bool:
        return self.status in FINISHED

    def record(self) -> dict[str, Any]:
        """The run's entry in ``sweep.json``."""
        s = self.summary or {}
        return {
            "condition": self.spec.condition,
            "options": {k: v for k, v in self.spec.options.items() if k != SEED_OPTION},
            "seed": self.spec.seed,
            "dir": self.spec.path,
            "status": self.status,
            "reused": self.reused,
            "completed": bool(s.get("completed")),
            "fell": bool(s.get("fell")),
            "goals_met": s.get("goals_met"),
            "goals_total": s.get("goals_total"),
            "total_searches": s.get("total_searches"),
            "wall_s": s.get("wall_s", self.wall_s),
            "reason": self.reason,
        }


@dataclass
class SweepOutcome:
    """Every run of the sweep (in the order given), the engine, and whether Ctrl-C ended it."""

    results: list[RunResult]
    engine: dict[str, Any]
    interrupted: bool = False


def classify(summary: Mapping[str, Any] | None, error: str | None) -> tuple[str, str | None]:
    """A run's status and reason from its summary and the worker's error (if any).

    ``completed`` (reason: the goals it missed, if any), ``stopped`` (the
    robot's safety ended it: reason the abort), ``failed`` (an exception, or
    no summary), ``interrupted`` (Ctrl-C reached the run).
    """
    abort = (summary or {}).get("abort") or {}
    if error == "interrupted" or abort.get("kind") == "interrupted":
        return "interrupted", "stopped by Ctrl-C before it finished"
    if error is not None:
        return "failed", error
    if summary is None:
        return "failed", "the run wrote no summary.json"
    if summary.get("completed"):
        missed = [t.get("name") for t in summary.get("transitions", []) if not t.get("met")]
        return "completed", ("goals missed: " + ", ".join(map(str, missed))) if missed else None
    where = (summary.get("current") or {}).get("name") or abort.get("transition")
    reason = f"{abort.get('kind')}: {abort.get('reason')}"
    return "stopped", f"{reason} (in {where})" if where else reason


# ------------------------------------------------------------------ on disk


def _check_specs(specs: Sequence[RunSpec]) -> None:
    seen: dict[str, RunSpec] = {}
    for spec in specs:
        p = PurePosixPath(spec.path)
        if not spec.path or p.is_absolute() or ".." in p.parts or p.parts[0] == STAGING:
            raise SweepError(f"run directory {spec.path!r}: expected a relative path in the sweep")
        if spec.path in seen:
            raise SweepError(
                f"two runs share the directory {spec.path!r} "
                f"({seen[spec.path].condition} and {spec.condition}): name the conditions apart"
            )
        seen[spec.path] = spec


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _existing(root: Path, spec: RunSpec) -> RunResult | None:
    """The finished run ``DIR`` holds for ``spec``, None if it must run.

    Raises SweepError when the directory holds something else.
    """
    run_dir = root / spec.path
    if not run_dir.exists():
        return None
    marker = _read_json(run_dir / MARKER_FILE)
    if marker is None:
        raise SweepError(
            f"{run_dir} exists but is not a run of a sweep (no readable {MARKER_FILE}); "
            "move it away or choose another --out (nothing was overwritten)"
        )
    if marker.get("identity") != spec.identity():
        raise SweepError(
            f"{run_dir} holds a run of another task or other options; "
            "choose another --out for this sweep (nothing was overwritten)"
        )
    if marker.get("status") not in FINISHED:
        return None
    summary = _read_json(run_dir / "summary.json")
    if summary is None:
        return None
    return RunResult(
        spec=spec,
        status=str(marker["status"]),
        reason=marker.get("reason"),
        summary=summary,
        reused=True,
        wall_s=marker.get("wall_s"),
        node=marker.get("node"),
    )


def _store(root: Path, result: RunResult, files: Mapping[str, bytes]) -> None:
    """Write a run's files and marker into a staging folder, then rename it into place."""
    spec = result.spec
    staging = root / STAGING / uuid.uuid4().hex
    staging.mkdir(parents=True)
    for rel, data in files.items():
        parts = PurePosixPath(rel).parts
        if PurePosixPath(rel).is_absolute() or ".." in parts:
            continue  # not ours to write: the worker only returns its run folder
        target = staging.joinpath(*parts)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    marker = {
        "identity": spec.identity(),
        "condition": spec.condition,
        "seed": spec.seed,
        "status": result.status,
        "reason": result.reason,
        "node": result.node,
        "wall_s": result.wall_s,
    }
    (staging / MARKER_FILE).write_text(json.dumps(marker, indent=1) + "\n")
    final = root / spec.path
    final.parent.mkdir(parents=True, exist_ok=True)
    old = None
    if final.exists():  # an earlier attempt that failed: _existing let it be replaced
        old = root / STAGING / (uuid.uuid4().hex + "-replaced")
        os.replace(final, old)
    os.replace(staging, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _store_tasks(root: Path, specs: Sequence[RunSpec]) -> dict[str, Any]:
    """Copy every task the runs use to ``DIR/task/<digest>/``; their index for sweep.json."""
    index: dict[str, Any] = {}
    for spec in specs:
        b = spec.bundle
        key = b.digest[:12]
        if key in index:
            continue
        folder = root / TASK_STORE / key
        if not folder.is_dir():
            staging = root / STAGING / uuid.uuid4().hex
            b.write(staging)
            folder.parent.mkdir(parents=True, exist_ok=True)
            os.replace(staging, folder)
        index[key] = {
            "source": b.source,
            "file": f"{TASK_STORE}/{key}/{b.root}",
            "files": sorted(b.files),
            "sha1": b.digest,
        }
    return index


def write_sweep_json(
    root: Path,
    *,
    engine: Mapping[str, Any],
    grid: Mapping[str, Any] | None,
    tasks: Mapping[str, Any],
    results: Sequence[RunResult],
    interrupted: bool = False,
) -> Path:
    """``DIR/sweep.json``: engine, grid, tasks, and one entry per run."""
    from proprio.behaviours.store import write_json_atomic

    path = Path(root) / SWEEP_FILE
    write_json_atomic(
        path,
        {
            "engine": dict(engine),
            "grid": dict(grid or {}),
            "tasks": dict(tasks),
            "interrupted": interrupted,
            "runs": [r.record() for r in results],
        },
    )
    return path


# ---------------------------------------------------------------------- Ray


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise SweepError(
            "sweeps run on Ray, which is not installed: pip install 'proprio[sweep]'"
        ) from exc
    return ray


def ray_version() -> str | None:
    """The installed Ray's version, None without Ray (nothing is started)."""
    try:
        from importlib.metadata import version

        return version("ray")
    except Exception:  # noqa: BLE001 - absent or broken metadata: no version to report
        return None


@contextmanager
def ray_session(workers: int | None, address: str | None) -> Iterator[dict[str, Any]]:
    """Ray for a sweep: the one already connected, the cluster at ``address``, or a
    local one with ``workers`` CPUs (stopped afterwards).  Yields the engine's facts."""
    ray = _import_ray()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started = False
    if ray.is_initialized():
        where = "connected"
    elif address:
        try:
            ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
        except Exception as exc:  # noqa: BLE001 - Ray raises several types for this
            raise SweepError(f"--address {address}: cannot connect to Ray there ({exc})") from exc
        started, where = True, address
    else:
        ray.init(
            num_cpus=workers or os.cpu_count() or 1,
            include_dashboard=False,
            log_to_driver=False,
            logging_level=logging.WARNING,
            object_store_memory=LOCAL_OBJECT_STORE_BYTES,
        )
        started, where = True, "local"
    try:
        cpus = float(ray.cluster_resources().get("CPU", 0.0))
        nodes = sum(1 for n in ray.nodes() if n.get("Alive"))
        yield {
            "name": "ray",
            "version": ray.__version__,
            "address": where,
            "nodes": nodes,
            "cpus": cpus,
            "workers": int(workers or max(1, int(cpus))),
        }
    finally:
        if started:
            ray.shutdown()


# ------------------------------------------------------------------ the loop

#: Called after every change: (results so far, the result that changed).
Listener = Callable[[Sequence[RunResult], RunResult], None]


def run_sweep(
    specs: Sequence[RunSpec],
    root: Path,
    *,
    grid: Mapping[str, Any] | None = None,
    workers: int | None = None,
    address: str | None = None,
    run_timeout_s: float | None = None,
    on_result: Listener | None = None,
    on_start: Callable[[Sequence[RunResult]], None] | None = None,
) -> SweepOutcome:
    """Run ``specs`` under ``root`` (see the module docstring); returns every result.

    ``on_start`` sees the results before any run starts (the reused ones
    finished); ``on_result`` is called as each run ends.  Raises SweepError,
    before anything runs, for a directory that holds other runs.
    """
    root = Path(root)
    _check_specs(specs)
    if root.is_dir() and any(root.iterdir()) and not (root / SWEEP_FILE).is_file():
        raise SweepError(
            f"{root} holds files but no {SWEEP_FILE}: not a sweep directory; "
            "choose another --out (nothing was written)"
        )
    root.mkdir(parents=True, exist_ok=True)
    # what an earlier call left half-assembled (Ctrl-C while storing) is no run
    shutil.rmtree(root / STAGING, ignore_errors=True)
    results = [_existing(root, s) or RunResult(s) for s in specs]
    tasks = _store_tasks(root, specs)
    engine: dict[str, Any] = {
        "name": "ray",
        "version": ray_version(),
        "address": address or "local",
        "workers": workers,
        "started": False,
    }
    pending = [r for r in results if not r.finished]

    def save(interrupted: bool = False) -> None:
        write_sweep_json(
            root, engine=engine, grid=grid, tasks=tasks, results=results, interrupted=interrupted
        )

    save()
    if on_start:
        on_start(results)
    if not pending:
        return SweepOutcome(results, engine)
    interrupted = False
    with ray_session(workers, address) as info:
        engine.update(info, started=True)
        try:
            _schedule(pending, root, info["workers"], run_timeout_s, results, on_result, save)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            save(interrupted)
            shutil.rmtree(root / STAGING, ignore_errors=True)
    return SweepOutcome(results, engine, interrupted)


def _forwarded_env() -> dict[str, str]:
    return {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}


def _payload(spec: RunSpec) -> dict[str, Any]:
    return {
        "files": dict(spec.bundle.files),
        "root": spec.bundle.root,
        "driver": spec.driver,
        "options": dict(spec.options),
        "env": _forwarded_env(),
    }


class _Pool:
    """``size`` warm worker actors; a killed or dead one is replaced by a new one."""

    def __init__(self, ray: Any, size: int) -> None:
        from proprio.sweep.worker import RunWorker

        self.ray = ray
        self.size = size
        self.actor_class = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(RunWorker)
        self.warming: dict[Any, Any] = {}  # ready() ref -> actor
        self.idle: list[Any] = []
        self.start_failures: list[str] = []
        for _ in range(size):
            self.spawn()

    def spawn(self) -> None:
        actor = self.actor_class.remote(_forwarded_env())
        self.warming[actor.ready.remote()] = actor

    def kill(self, actor: Any) -> None:
        self.ray.kill(actor, no_restart=True)

    def settle(self, ready: Sequence[Any]) -> None:
        """Move the actors whose warm-up ended to ``idle`` (or forget the failed)."""
        for ref in ready:
            actor = self.warming.pop(ref)
            try:
                self.ray.get(ref)
            except Exception as exc:  # noqa: BLE001 - a worker that cannot start
                first = (str(exc).strip().splitlines() or [""])[0]
                self.start_failures.append(f"{type(exc).__name__}: {first}")
                self.kill(actor)
                continue
            self.idle.append(actor)

    def close(self, busy: Sequence[Any]) -> None:
        for actor in [*self.idle, *self.warming.values(), *busy]:
            self.kill(actor)


#: A worker that could not start is replaced at most this many times per sweep.
MAX_START_FAILURES = 3


def _schedule(
    pending: Sequence[RunResult],
    root: Path,
    workers: int,
    run_timeout_s: float | None,
    results: Sequence[RunResult],
    on_result: Listener | None,
    save: Callable[[], None],
) -> None:
    """Hand the pending runs to ``workers`` warm actors until every one has ended."""
    import ray

    pool = _Pool(ray, workers)
    queue = list(pending)
    in_flight: dict[Any, tuple[RunResult, Any, float]] = {}  # run ref -> (result, actor, t0)

    def finish(result: RunResult, files: Mapping[str, bytes] | None) -> None:
        if result.status != "interrupted":
            _store(root, result, files or {})
        save()
        if on_result:
            on_result(results, result)

    try:
        while queue or in_flight:
            while queue and pool.idle:
                result, actor = queue.pop(0), pool.idle.pop()
                result.status = "running"
                ref = actor.run.remote(_payload(result.spec))
                in_flight[ref] = (result, actor, time.monotonic())
            if not in_flight and not pool.warming:
                raise SweepError(
                    "no sweep worker could start (is proprio installed on every Ray node?): "
                    + "; ".join(pool.start_failures[-2:])
                )
            wait_s = POLL_S
            if run_timeout_s is not None and in_flight:
                oldest = min(t for _, _, t in in_flight.values())
                wait_s = max(0.0, min(POLL_S, oldest + run_timeout_s - time.monotonic()))
            refs = [*in_flight, *pool.warming]
            ready, _ = ray.wait(refs, num_returns=1, timeout=wait_s)
            pool.settle([r for r in ready if r in pool.warming])
            for ref in (r for r in ready if r in in_flight):
                result, actor, t0 = in_flight.pop(ref)
                files, alive = _collect(ray, ref, result, time.monotonic() - t0)
                if alive:
                    pool.idle.append(actor)
                else:
                    pool.kill(actor)
                    _respawn(pool)
                finish(result, files)
            if run_timeout_s is not None:
                now = time.monotonic()
                for ref, (result, actor, t0) in list(in_flight.items()):
                    if now - t0 > run_timeout_s:
                        del in_flight[ref]
                        pool.kill(actor)
                        _respawn(pool)
                        result.status = "timeout"
                        result.reason = f"timed out after {run_timeout_s:g} s (--run-timeout)"
                        result.wall_s = now - t0
                        finish(result, None)
    except KeyboardInterrupt:
        for result, _, _ in in_flight.values():
            result.status, result.reason = "interrupted", "stopped by Ctrl-C before it finished"
        for result in queue:
            result.status, result.reason = "pending", "not started (the sweep was interrupted)"
        raise
    finally:
        pool.close([actor for _, actor, _ in in_flight.values()])


def _respawn(pool: _Pool) -> None:
    if len(pool.start_failures) < MAX_START_FAILURES:
        pool.spawn()


def _collect(
    ray: Any, ref: Any, result: RunResult, elapsed_s: float
) -> tuple[dict[str, bytes] | None, bool]:
    """Fill ``result`` from the finished run ``ref``: (the run's files, the worker lives)."""
    try:
        reply = ray.get(ref)
    except Exception as exc:  # noqa: BLE001 - a dead worker, a Ray fault: this run's reason
        first = (str(exc).strip().splitlines() or [""])[0]
        result.status, result.reason = "failed", f"{type(exc).__name__}: {first}"
        result.wall_s = elapsed_s
        return None, False
    files: dict[str, bytes] = reply.get("files") or {}
    summary = None
    if "summary.json" in files:
        try:
            summary = json.loads(files["summary.json"])
        except ValueError:
            summary = None
    result.summary = summary
    result.status, result.reason = classify(summary, reply.get("error"))
    result.node = reply.get("node")
    result.wall_s = reply.get("wall_s")
    return files, True
