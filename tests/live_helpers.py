"""Shared pieces of the live-view tests: a fake run that feeds a publisher, HTTP helpers."""

from __future__ import annotations

import http.client
import json
import threading
from collections.abc import Callable, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

from fakes import FakeDriver, FakeSensor, roll_model, roll_plan, roll_spec

from proprio.behaviours import SearchLog, TrajectoryStore, build_tree, run_until_done
from proprio.behaviours.store import to_jsonable
from proprio.live.publisher import LivePublisher
from proprio.sensing.rig import default_rig

__all__ = ["HoldingPublisher", "fake_run", "request"]


class HoldingPublisher(LivePublisher):
    """A publisher that holds the run after the tick that logged the ``hold_at``-th
    search (or the first row ``hold_at(row)`` is true for) until the test releases
    it: the test's own control over the run, so that a browser or a request sees it
    mid-run however fast or slow the machine is."""

    def __init__(self, hold_at: int | Callable[[Mapping[str, Any]], bool]):
        super().__init__()
        self.hold_at = hold_at
        self.held = threading.Event()
        self.release = threading.Event()
        self._reached = False

    def _searched(self, row: Mapping[str, Any]) -> None:
        super()._searched(row)
        hold = self.hold_at
        self._reached = self._reached or (
            self._rows >= hold if isinstance(hold, int) else bool(hold(row))
        )

    def post_tick(self, inner: Any) -> Any:
        tick = super().post_tick(inner)

        def held(tree: Any) -> None:
            tick(tree)
            if self._reached and not self.held.is_set():
                self.held.set()
                self.release.wait()

        return held


def fake_run(out: Path, publisher: LivePublisher | None = None, **spec: Any) -> dict[str, Any]:
    """The fake robot searches one roll transition, with the runner's hooks on
    ``publisher``; leaves plan.json, searches.jsonl and summary.json in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    plan = roll_plan(roll_spec(**spec))
    driver = FakeDriver()
    sensor = FakeSensor(driver, roll_model())
    store = TrajectoryStore(directory=out)
    (out / "plan.json").write_text(
        json.dumps(
            {
                "name": plan.name,
                "source": plan.source,
                "transitions": [to_jsonable(asdict(t)) for t in plan.transitions],
            }
        )
    )
    results: list[Any] = []
    on_done = results.append

    def post_tick(tree: Any) -> None:
        return None

    if publisher is not None:
        publisher.run_started(
            plan=plan,
            rig=default_rig(),
            driver_name="fake",
            options={"seed": "1"},
            out_dir=out,
            results=[],
        )
        on_done, post_tick = publisher.transition_done(on_done), publisher.post_tick(post_tick)
    tree = build_tree(plan, on_transition_done=on_done)
    with SearchLog(out / "searches.jsonl") as log:
        logger = log if publisher is None else publisher.logger(log)
        tree.setup(driver=driver, sensor=sensor, store=store, logger=logger)
        status = run_until_done(tree, post_tick=post_tick)
    summary = {
        "task": plan.name,
        "driver": "fake",
        "completed": status.name == "SUCCESS",
        "transitions": [r.to_dict() for r in results],
        "goals_met": sum(1 for r in results if r.met),
        "goals_total": len(plan.transitions),
        "abort": None,
    }
    if publisher is not None:
        publisher.run_finished(summary)
    (out / "summary.json").write_text(json.dumps(summary))
    return summary


def request(
    port: int,
    path: str,
    *,
    method: str = "GET",
    headers: dict[str, str] | None = None,
    host: str = "127.0.0.1",
    source: str | None = None,
) -> tuple[int, dict[str, str], bytes]:
    """One HTTP request to the server on ``host:port`` (from ``source``, when given)."""
    conn = http.client.HTTPConnection(
        host, port, timeout=30, source_address=None if source is None else (source, 0)
    )
    try:
        conn.request(method, path, headers=headers or {})
        response = conn.getresponse()
        return response.status, dict(response.getheaders()), response.read()
    finally:
        conn.close()
