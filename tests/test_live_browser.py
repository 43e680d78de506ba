"""The live view in a real browser: headless Chromium on the page of a running
``tasks/shift_cop.yaml`` and on ``proprio view`` of the run it recorded.

The run is held (in its own thread, by the test's publisher) after its third
search until the browser has looked, so the page is seen mid-run however fast
the machine is.  What the DOM shows is compared with what the run itself
says: the blackboard while it is held, summary.json and searches.jsonl after.
Screenshots are saved in the test's temporary directory.

Chromium is the distribution's (Debian's ``chromium``, installed by
``.ci/run``), driven through Playwright's Python package; Playwright never
downloads a browser here.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import py_trees
import pytest
from live_helpers import HoldingPublisher

from proprio.behaviours import SearchLog
from proprio.behaviours.blackboard import KEY_SEARCH, absolute_key
from proprio.live.server import LiveServer
from proprio.runner import run_task

ROOT = Path(__file__).resolve().parents[1]
SHIFT_COP = str(ROOT / "tasks" / "shift_cop.yaml")
CHROMIUM = Path("/usr/bin/chromium")
#: A fresh profile, nothing fetched from anywhere (the machine may be offline).
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
#: The search after whose tick the run waits for the browser.
HOLD_AT_SEARCH = 3
#: Waiting for the page is waiting for an event; this only bounds a failure (ms).
PAGE_TIMEOUT_MS = 120_000
VIEWPORT = {"width": 1500, "height": 950}

pytestmark = [
    pytest.mark.sim,
    pytest.mark.skipif(
        not CHROMIUM.exists(),
        reason="headless Chromium is not installed (/usr/bin/chromium: apt-get install "
        "chromium chromium-driver; .ci/run does)",
    ),
]


@contextmanager
def chromium() -> Iterator[Any]:
    """A headless Chromium page with a fresh profile; page errors fail the test."""
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as profile, sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            profile,
            executable_path=str(CHROMIUM),
            headless=True,
            args=CHROMIUM_ARGS,
            viewport=VIEWPORT,
        )
        context.set_default_timeout(PAGE_TIMEOUT_MS)
        page = context.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        try:
            yield page
        finally:
            context.close()
        assert not errors, errors


def _dom(page: Any) -> dict[str, Any]:
    """What the page shows, read from its DOM (and uPlot's own data)."""
    return page.evaluate(
        """() => {
          const q = (s) => document.querySelector(s);
          const nodes = [...document.querySelectorAll('.node')];
          return {
            mode: q('#mode').textContent,
            task: q('#task').textContent,
            transition: q('#transition').textContent,
            goals: q('#goals-count').textContent,
            misses: [...document.querySelectorAll('#misses .miss')].map((e) => e.textContent),
            searches: q('#searches').textContent,
            root: nodes[0].dataset.status,
            transition_status: q('.node.transition-root[data-name="a_b"]').dataset.status,
            statuses: nodes.map((n) => n.dataset.status),
            current_nodes: nodes.filter((n) => n.classList.contains('current')).length,
            points: Number(q('#cost-plot').dataset.points),
            plotted: window.proprioLive.plots.cost.data[0].length,
            plot_canvas: !!q('#cost-plot canvas'),
            cop_dots: document.querySelectorAll('#topview .cop-base').length,
            shoes: document.querySelectorAll('#topview .shoe').length,
            frame_width: q('#frame').naturalWidth,
            slider_hidden: q('#slider-bar').hidden,
            slider_max: Number(q('#slider').max),
          };
        }"""
    )


@pytest.fixture(scope="module")
def watched_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """shift_cop run with --live, watched by Chromium while held and after it ended."""
    out = tmp_path_factory.mktemp("live_run") / "run"
    shots = tmp_path_factory.mktemp("live_screenshots")
    publisher = HoldingPublisher(HOLD_AT_SEARCH)
    server = LiveServer(publisher=publisher).start()
    seen: dict[str, Any] = {"shots": shots}
    failures: list[BaseException] = []
    run_over = threading.Event()

    def watch() -> None:
        try:
            while not publisher.held.wait(0.05):
                if run_over.is_set():
                    raise AssertionError("the run ended before it reached the hold")
            with chromium() as page:
                page.goto(server.url)
                page.wait_for_function(
                    f"() => {{ const d = window.proprioLive.state.data;"
                    f" return d && d.rows.length >= {HOLD_AT_SEARCH} && d.statuses &&"
                    f" document.querySelector('.node[data-status=running]') }}"
                )
                # the run waits in its thread: the blackboard holds still
                state = py_trees.blackboard.Blackboard.storage[absolute_key(KEY_SEARCH)]
                seen["held_blackboard"] = {
                    "name": state.name,
                    "searches": state.searches,
                    "history": len(state.history),
                }
                seen["held"] = _dom(page)
                page.screenshot(path=shots / "live_running.png")
                publisher.release.set()
                page.wait_for_function(
                    "() => document.body.dataset.final === '1' &&"
                    " document.getElementById('frame').naturalWidth > 0"
                )
                seen["done"] = _dom(page)
                page.screenshot(path=shots / "live_done.png", full_page=True)
        except BaseException as e:  # noqa: BLE001 - re-raised in the test's thread
            failures.append(e)
        finally:
            publisher.release.set()

    watcher = threading.Thread(target=watch, name="browser")
    watcher.start()
    try:
        seen["summary"] = run_task(SHIFT_COP, out_dir=out, quiet=True, live=publisher)
    finally:
        run_over.set()
        publisher.release.set()
        watcher.join()
        server.close(grace_s=0.0)
    if failures:
        raise failures[0]
    seen["out"] = out
    return seen


def test_the_page_of_a_running_run_shows_the_search_as_it_goes(watched_run: dict) -> None:
    held, bb = watched_run["held"], watched_run["held_blackboard"]
    assert held["mode"] == "live" and held["task"] == "shift_cop"
    assert held["transition"] == bb["name"] == "a_b"
    assert held["transition_status"] == "running" and held["root"] == "running"
    assert held["current_nodes"] > 1  # the current transition's subtree is highlighted
    assert {"success", "running"} <= set(held["statuses"])
    assert held["goals"] == "0 of 1"
    assert held["searches"] == str(bb["searches"])
    # the cost plot: one point per base point the blackboard holds
    assert held["points"] == held["plotted"] == bb["history"] >= 1
    assert held["plot_canvas"] and held["shoes"] == 2
    assert (watched_run["shots"] / "live_running.png").stat().st_size > 10_000


def test_the_page_follows_the_run_to_its_end(watched_run: dict) -> None:
    done, summary = watched_run["done"], watched_run["summary"]
    (result,) = summary["transitions"]
    assert summary["completed"] and result["met"]
    assert done["transition"] == "a_b"
    assert done["transition_status"] == "success" and done["root"] == "success"
    assert done["goals"] == "1 of 1" and done["misses"] == []
    assert done["searches"] == str(summary["total_searches"])
    # one point per recorded update: f(q_0) and each of the updates
    assert done["points"] == done["plotted"] == result["updates"] + 1
    assert done["frame_width"] > 0  # the camera frame, tags outlined
    assert done["slider_hidden"]
    assert (watched_run["shots"] / "live_done.png").stat().st_size > 10_000


@contextmanager
def proprio_view(run_dir: Path) -> Iterator[str]:
    """``proprio view RUN_DIR`` in a subprocess; its URL; Ctrl-C ends it (exit 0)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "proprio", "view", str(run_dir)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        line = proc.stdout.readline() if proc.stdout else ""
        assert line.startswith("live view: http://127.0.0.1:"), (line, proc.stderr.read())
        yield line.split()[2]
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait() == 0


def test_proprio_view_replays_the_recorded_run_with_a_slider(
    watched_run: dict, tmp_path: Path
) -> None:
    out, summary = watched_run["out"], watched_run["summary"]
    (result,) = summary["transitions"]
    rows = SearchLog.read(out / "searches.jsonl")
    with proprio_view(out) as url, chromium() as page:
        page.goto(url)
        page.wait_for_function("() => document.body.dataset.ready === '1'")
        end = _dom(page)
        assert end["mode"] == "recorded" and end["transition"] == "a_b"
        assert end["transition_status"] == "success" and end["root"] == "success"
        assert end["goals"] == "1 of 1"
        assert end["points"] == end["plotted"] == result["updates"] + 1
        assert not end["slider_hidden"] and end["slider_max"] == len(rows) - 1
        assert end["searches"] == f"{len(rows)} of {len(rows)}"
        # back to the middle of the search: the records up to that search only
        k = len(rows) // 2
        page.eval_on_selector(
            "#slider", "(e, k) => { e.value = k; e.dispatchEvent(new Event('input')); }", k
        )
        page.wait_for_function(
            f"() => document.getElementById('searches').textContent === '{k + 1} of {len(rows)}'"
        )
        page.wait_for_function("() => !window.proprioLive.state.pending")
        middle = _dom(page)
        # a search around base point u means base point u was recorded
        updates_seen = {r["update"] for r in rows[: k + 1]}
        assert middle["points"] == middle["plotted"] == len(updates_seen)
        assert middle["cop_dots"] == len(updates_seen)
        assert middle["transition_status"] == "running" and middle["goals"] == "0 of 1"
        page.screenshot(path=tmp_path / "view_middle.png", full_page=True)
    assert (tmp_path / "view_middle.png").stat().st_size > 10_000
