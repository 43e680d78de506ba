"""The run side of the live view: publish what was measured, never wait for a browser.

:class:`LivePublisher` is the one object :func:`proprio.runner.run_task`
is handed (``live=``).  The runner calls its hooks where it already holds
the data; each hook only puts a reference into a bounded queue or a
latest-value slot and returns.  A server thread
(:class:`proprio.live.server.LiveServer`) drains them, builds the page's
record and talks to browsers; a slow, stalled or absent browser therefore
costs the search nothing, and a full queue drops an event (counted in
:attr:`LivePublisher.dropped`) instead of blocking.

The hooks, in the order a run calls them:

- :meth:`camera` wraps the driver the sensor reads, so each captured frame
  lands in the latest-frame slot (one reference, no copy, no encoding);
- :meth:`run_started`: the plan, the rig, the driver, its options, the
  results already stored (``--resume``) and where the search log stood;
- :meth:`logger` wraps the search log: every row written to
  ``searches.jsonl`` is published as it is;
- :meth:`post_tick` wraps the runner's per-tick handler: after a tick in
  which a search was logged, a transition ended or the root's status
  changed, the node statuses and the blackboard's current search are
  published; a Stop request raises :class:`StopRequested` here, between
  two ticks, so the run stops exactly as Ctrl-C stops it;
- :meth:`transition_done` wraps the per-transition callback;
- :meth:`run_finished` gets the summary before it is written, and names the
  Stop button as what stopped the run when it was.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Status

from proprio.behaviours.blackboard import KEY_SEARCH, SearchState, absolute_key
from proprio.behaviours.collaborators import SearchLogger

__all__ = [
    "EVENT_QUEUE_SIZE",
    "STOP_REASON",
    "Event",
    "LivePublisher",
    "StopRequested",
    "status_letters",
]

#: Events held for the server thread (it drains them every few tens of ms;
#: a walk logs a few searches per second, so this is minutes of slack).
EVENT_QUEUE_SIZE = 10_000
#: The abort reason a run stopped from the page reports (summary.json).
STOP_REASON = "stopped by the user (Stop in the live view)"
#: py_trees status -> the one-letter code of the stream.
_LETTERS: dict[Status, str] = {
    Status.SUCCESS: "S",
    Status.FAILURE: "F",
    Status.RUNNING: "R",
    Status.INVALID: "I",
}


class StopRequested(KeyboardInterrupt):
    """Raised between two ticks when the page's Stop was pressed with the token.

    A KeyboardInterrupt, so the runner handles it exactly as Ctrl-C: the
    tree is interrupted (moves cancelled, the robot holds where it is), the
    summary is written, and ``--resume`` continues the run.
    """


@dataclass(frozen=True)
class Event:
    """One published item: ``kind`` names it, ``data`` holds references, ``t`` is
    the monotonic clock at publication (s), for elapsed time and rates."""

    kind: str
    data: Any
    t: float


def status_letters(nodes: list[py_trees.behaviour.Behaviour]) -> str:
    """Each node's status as one letter (S, F, R, I), in ``nodes`` order."""
    return "".join(_LETTERS.get(n.status, "I") for n in nodes)


def preorder(root: py_trees.behaviour.Behaviour) -> list[py_trees.behaviour.Behaviour]:
    """The nodes of a tree in the order ``proprio show`` prints them (parents first)."""
    out: list[py_trees.behaviour.Behaviour] = []
    stack = [root]
    while stack:
        node = stack.pop()
        out.append(node)
        stack.extend(reversed(node.children))
    return out


class _CameraTee:
    """The driver as the sensor sees it; every captured frame is also published."""

    def __init__(self, driver: Any, publisher: LivePublisher):
        self._driver = driver
        self._publisher = publisher

    def capture(self) -> Any:
        frame = self._driver.capture()
        self._publisher._new_frame(frame)
        return frame

    def capture_regions(self) -> Any:
        """A driver's region readout, published as it is (the page shows the regions)."""
        frame = self._driver.capture_regions()
        self._publisher._new_frame(frame)
        return frame

    def __getattr__(self, name: str) -> Any:
        if name == "capture_regions" and not hasattr(self._driver, name):
            raise AttributeError(name)  # the sensor then takes full frames
        return getattr(self._driver, name)


class _LogTee:
    """The search log as the tree sees it; every row written is also published."""

    def __init__(self, log: SearchLogger, publisher: LivePublisher):
        self._log = log
        self._publisher = publisher

    def write(self, row: Mapping[str, Any]) -> None:
        self._log.write(row)
        self._publisher._searched(row)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._log, name)


class LivePublisher:
    """What a run publishes for the live view (see the module docstring).

    Thread use: the hooks run in the run's thread; :meth:`drain`,
    :meth:`latest_frame` and :meth:`request_stop` in the server's.  The
    queue and the stop flag are thread-safe; the frame slot is one
    reference assignment.
    """

    def __init__(self, *, queue_size: int = EVENT_QUEUE_SIZE) -> None:
        self._events: queue.Queue[Event] = queue.Queue(maxsize=queue_size)
        self._stop = threading.Event()
        self._stop_reason: str | None = None
        self._frame: tuple[int, Any] | None = None
        self._frames = 0
        self._rows = 0
        self._published_rows = -1
        self._dirty = True
        self._root_status: Status | None = None
        self._nodes: list[py_trees.behaviour.Behaviour] | None = None
        self._state_id: int | None = None
        self._history_sent = 0
        #: events the full queue could not take (the page says so)
        self.dropped = 0
        #: seconds spent in the hooks (the run thread's share of the overhead)
        self.hook_s = 0.0
        #: ticks whose tree could not be published (a fault of the view; the run goes on)
        self.faults = 0
        self.finished = threading.Event()

    # --- publishing ------------------------------------------------------
    def _put(self, kind: str, data: Any) -> None:
        try:
            self._events.put_nowait(Event(kind, data, time.monotonic()))
        except queue.Full:
            self.dropped += 1

    def _new_frame(self, frame: Any) -> None:
        t0 = time.thread_time()
        self._frames += 1
        self._frame = (self._frames, frame)
        self.hook_s += time.thread_time() - t0

    def _searched(self, row: Mapping[str, Any]) -> None:
        t0 = time.thread_time()
        self._rows += 1
        self._put("search", row)
        self.hook_s += time.thread_time() - t0

    # --- the runner's hooks ----------------------------------------------
    def camera(self, driver: Any) -> Any:
        """``driver`` for the sensor: its frames are also published."""
        return _CameraTee(driver, self)

    def logger(self, log: SearchLogger) -> SearchLogger:
        """``log`` for the tree: its rows are also published."""
        return _LogTee(log, self)

    def run_started(
        self,
        *,
        plan: Any,
        rig: Any,
        driver_name: str,
        options: Mapping[str, str],
        out_dir: Path,
        results: list[Any],
    ) -> None:
        """The run's fixed facts; rows already in ``searches.jsonl`` (a resumed
        run appends to it) are read by the server up to the size it has now."""
        log = Path(out_dir) / "searches.jsonl"
        try:
            offset = log.stat().st_size
        except OSError:  # no log yet: a fresh run
            offset = 0
        self._put(
            "start",
            {
                "plan": plan,
                "rig": rig,
                "driver": driver_name,
                "options": dict(options),
                "out_dir": str(out_dir),
                "results": list(results),
                "log_path": str(log),
                "log_offset": offset,
            },
        )

    def transition_done(self, inner: Callable[[Any], None]) -> Callable[[Any], None]:
        """``inner`` (the runner's callback), then publish the result."""

        def done(result: Any) -> None:
            inner(result)
            self._put("result", result)
            self._dirty = True

        return done

    def post_tick(
        self, inner: Callable[[py_trees.trees.BehaviourTree], None]
    ) -> Callable[[py_trees.trees.BehaviourTree], None]:
        """``inner`` (the runner's progress line), then publish the tree if it moved on."""

        def tick(tree: py_trees.trees.BehaviourTree) -> None:
            inner(tree)
            t0 = time.thread_time()
            try:
                if self._stop.is_set():
                    raise StopRequested(self._stop_reason or STOP_REASON)
                root = tree.root.status
                if self._dirty or self._rows != self._published_rows or root != self._root_status:
                    self._publish_tree(tree)
            except StopRequested:
                raise
            except Exception as e:  # noqa: BLE001 - the view must never stop a run
                self.faults += 1
                self._put("fault", f"{type(e).__name__}: {e}")
                self._dirty = False
                self._published_rows, self._root_status = self._rows, tree.root.status
            finally:
                self.hook_s += time.thread_time() - t0

        return tick

    def run_finished(self, summary: dict[str, Any]) -> None:
        """The summary about to be written; a Stop from the page is named as its cause."""
        try:
            abort = summary.get("abort")
            stopped_here = isinstance(abort, dict) and abort.get("kind") == "interrupted"
            if self._stop.is_set() and stopped_here:
                abort["reason"] = self._stop_reason or STOP_REASON
            self._put("summary", dict(summary))
        finally:
            self.finished.set()

    def _publish_tree(self, tree: py_trees.trees.BehaviourTree) -> None:
        if self._nodes is None:
            self._nodes = preorder(tree.root)
            self._put("tree", tree.root)
        state = py_trees.blackboard.Blackboard.storage.get(absolute_key(KEY_SEARCH))
        current: dict[str, Any] | None = None
        if isinstance(state, SearchState):
            if id(state) != self._state_id:
                self._state_id, self._history_sent = id(state), 0
            history = state.history[self._history_sent :]
            self._history_sent += len(history)
            current = {
                "name": state.name,
                "spec": state.spec,
                "updates": state.updates,
                "searches": state.searches,
                "converged": state.converged,
                "reason": state.reason,
                "history_from": self._history_sent - len(history),
                "history": list(history),
            }
        feedback = {i: n.feedback_message for i, n in enumerate(self._nodes) if n.feedback_message}
        self._put(
            "statuses",
            {"statuses": status_letters(self._nodes), "feedback": feedback, "current": current},
        )
        self._published_rows = self._rows
        self._root_status = tree.root.status
        self._dirty = False

    # --- the server's side -----------------------------------------------
    def drain(self, limit: int = 1000) -> list[Event]:
        """Up to ``limit`` published events, oldest first (never blocks)."""
        out: list[Event] = []
        while len(out) < limit:
            try:
                out.append(self._events.get_nowait())
            except queue.Empty:
                break
        return out

    def latest_frame(self) -> tuple[int, Any] | None:
        """(frame number, the driver's CameraFrame) of the last capture, or None."""
        return self._frame

    def request_stop(self, reason: str = STOP_REASON) -> None:
        """Ask the run to stop at its next tick (as Ctrl-C does)."""
        self._stop_reason = reason
        self._stop.set()

    @property
    def stop_requested(self) -> bool:
        return self._stop.is_set()
