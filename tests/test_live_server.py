"""The live view without a browser or a simulator: what is published, what is served,
who may connect, what Stop needs, and the one-line errors of the command line.

The fake robot (tests/fakes.py) searches a roll transition with the runner's
hooks on a publisher; the server is asked over plain HTTP on 127.0.0.1.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from live_helpers import fake_run, request

from proprio.behaviours import SearchLog, run_until_done
from proprio.cli import main
from proprio.errors import EXIT_USAGE
from proprio.live.errors import LiveError, NotARunError
from proprio.live.publisher import LivePublisher, StopRequested
from proprio.live.record import RunRecord, load_run_dir
from proprio.live.server import STOP_TOKEN_HEADER, LiveServer
from proprio.live.session import parse_port

ROOT = Path(__file__).resolve().parents[1]
STATIC = ROOT / "proprio" / "live" / "static"


def _drain(publisher: LivePublisher) -> list:
    return publisher.drain(limit=1_000_000)


def _wait_for(predicate, what: str, polls: int = 2_000) -> None:
    """Wait for the server thread to have done something (it drains every 50 ms)."""
    for _ in range(polls):
        if predicate():
            return
        time.sleep(0.01)
    raise AssertionError(f"the server never {what}")


# ------------------------------------------------------------------ publisher


def test_the_publisher_sends_every_search_and_the_tree_after_each(tmp_path: Path) -> None:
    pub = LivePublisher()
    summary = fake_run(tmp_path, pub)
    events = _drain(pub)
    kinds = [e.kind for e in events]
    rows = SearchLog.read(tmp_path / "searches.jsonl")
    assert kinds[0] == "start" and kinds[-1] == "summary"
    assert kinds.count("tree") == 1 and kinds.count("result") == 1
    searched = [e.data for e in events if e.kind == "search"]
    assert [r["search"] for r in searched] == [r["search"] for r in rows]
    # after every tick that logged a search, the statuses follow before the next search
    flow = [k for k in kinds if k != "tree"]  # the structure goes once, before the first
    after = [flow[i + 1] for i, k in enumerate(flow) if k == "search"]
    assert set(after) == {"statuses"}, after
    assert kinds.index("tree") < kinds.index("statuses")
    last = [e.data for e in events if e.kind == "statuses"][-1]
    assert last["statuses"][0] == "S"  # the root succeeded
    record = RunRecord("live")
    for e in events:
        record.apply(e)
    result = summary["transitions"][0]
    assert len(record.histories[result["name"]]) == result["updates"] + 1
    assert len(record.rows) == result["searches"] == len(rows)
    assert record.tree[0]["name"] == "test plan"
    assert [n["name"] for n in record.tree if n["is_transition"]] == [result["name"]]


def test_a_full_queue_drops_and_never_waits() -> None:
    """Nobody drains (no server, or one starved): publishing still returns at once."""
    pub = LivePublisher(queue_size=3)
    log = pub.logger(_NullLog())
    for i in range(10):
        log.write({"transition": "a", "search": i + 1})
    assert pub.dropped == 7
    assert len(_drain(pub)) == 3


class _NullLog:
    def write(self, row) -> None:  # noqa: ANN001 - a SearchLogger
        pass


def test_stop_is_raised_at_the_next_tick_as_ctrl_c(tmp_path: Path) -> None:
    from fakes import FakeDriver, FakeSensor, roll_model, roll_plan, roll_spec

    from proprio.behaviours import TrajectoryStore, build_tree

    pub = LivePublisher()
    tree = build_tree(roll_plan(roll_spec()))
    driver = FakeDriver()
    tree.setup(driver=driver, sensor=FakeSensor(driver, roll_model()), store=TrajectoryStore())
    ticks = []
    tick = pub.post_tick(lambda t: ticks.append(1))
    tick(tree)  # a tick before the request: nothing happens
    pub.request_stop()
    with pytest.raises(StopRequested) as info:
        run_until_done(tree, post_tick=tick)
    assert isinstance(info.value, KeyboardInterrupt)
    assert len(ticks) == 2  # stopped right after the first tick that followed the request
    summary = {"abort": {"kind": "interrupted", "reason": "stopped by the user (Ctrl-C)"}}
    pub.run_finished(summary)
    assert summary["abort"]["reason"] == "stopped by the user (Stop in the live view)"


# ------------------------------------------------------------------ the record of a run directory


def test_a_run_directory_reads_as_the_live_record(tmp_path: Path) -> None:
    pub = LivePublisher()
    fake_run(tmp_path, pub)
    live = RunRecord("live")
    for e in _drain(pub):
        live.apply(e)
    view = load_run_dir(tmp_path)
    assert view.rows == live.rows
    assert [t["name"] for t in view.transitions] == [t["name"] for t in live.transitions]
    assert view.transitions[0]["cop_target_m"] == live.transitions[0]["cop_target_m"]
    assert view.results == live.summary["transitions"]
    # the task file of a test plan does not exist: a flat tree of the transitions
    assert [n["name"] for n in view.tree] == ["test plan", "a->b"]


def test_a_directory_without_a_run_is_not_a_run(tmp_path: Path) -> None:
    with pytest.raises(NotARunError, match="not a run directory"):
        load_run_dir(tmp_path)
    (tmp_path / "summary.json").write_text("{torn")
    with pytest.raises(NotARunError, match="unreadable"):
        load_run_dir(tmp_path)


# ------------------------------------------------------------------ serving


@pytest.fixture
def live_server():
    pub = LivePublisher()
    with LiveServer(publisher=pub, token="secret-token") as server:
        yield server, pub


def test_the_page_and_its_plot_library_are_served_from_the_package(live_server) -> None:
    server, _ = live_server
    status, headers, body = request(server.port, "/")
    assert status == 200 and b'src="/static/app.js"' in body
    assert "default-src 'self'" in headers["Content-Security-Policy"]
    status, _, js = request(server.port, "/static/vendor/uplot/uPlot.iife.min.js")
    assert status == 200 and b"uPlot" in js
    assert (STATIC / "vendor" / "uplot" / "LICENSE").read_text().startswith("The MIT License")
    # offline: nothing the page loads comes from elsewhere
    for page in ("index.html", "app.js", "style.css"):
        # (the SVG namespace is a name, not an address)
        text = (STATIC / page).read_text().replace('"http://www.w3.org/2000/svg"', "")
        assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", text), page
        assert "http://" not in text and "https://" not in text, page


def test_by_default_only_127_0_0_1_may_connect(live_server) -> None:
    server, _ = live_server
    assert server.host == "127.0.0.1" and server.loopback
    assert request(server.port, "/api/run")[0] == 200
    # the socket listens on 127.0.0.1 alone: another address of the loopback is refused
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.2", server.port), timeout=30).close()
    # a peer other than 127.0.0.1 is answered 403
    assert request(server.port, "/api/run", source="127.0.0.2")[0] == 403
    # so is a page elsewhere that rebinds its name to 127.0.0.1
    evil = {"Host": f"evil.example:{server.port}"}
    assert request(server.port, "/api/run", headers=evil)[0] == 403
    assert request(server.port, "/", headers={"Host": f"localhost:{server.port}"})[0] == 200


def test_stop_without_the_token_changes_nothing(live_server) -> None:
    server, pub = live_server
    for headers in ({}, {STOP_TOKEN_HEADER: "guess"}, {STOP_TOKEN_HEADER: ""}):
        status, _, body = request(server.port, "/api/stop", method="POST", headers=headers)
        assert status == 403, headers
        assert "token" in json.loads(body)["error"]
        assert not pub.stop_requested
    assert request(server.port, "/api/stop")[0] == 405  # read-only: no GET that acts
    assert not pub.stop_requested
    status, _, _ = request(
        server.port, "/api/stop", method="POST", headers={STOP_TOKEN_HEADER: "secret-token"}
    )
    assert status == 200 and pub.stop_requested


def test_a_recorded_run_offers_no_stop_and_no_stream(tmp_path: Path) -> None:
    fake_run(tmp_path)
    with LiveServer(run_dir=tmp_path) as server:
        assert server.token is None
        status, _, body = request(server.port, "/api/run")
        payload = json.loads(body)
        assert status == 200 and payload["mode"] == "view"
        assert len(payload["rows"]) == payload["summary"]["transitions"][0]["searches"]
        assert request(server.port, "/api/stop", method="POST")[0] in (404, 405)
        assert request(server.port, "/events")[0] == 404


def test_a_browser_that_stops_reading_is_dropped_and_blocks_nothing(tmp_path: Path) -> None:
    pub = LivePublisher()
    with LiveServer(publisher=pub, client_queue_size=20) as server:
        stalled = socket.socket()
        stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stalled.connect(("127.0.0.1", server.port))
        stalled.sendall(f"GET /events HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n\r\n".encode())
        _wait_for(lambda: server.clients == 1, "took the stalled browser")
        log = pub.logger(_NullLog())
        # big rows fill the socket buffers and then the browser's queue; each batch is
        # drained by the server before the next, so the run side never waits on it
        big = "x" * 50_000
        sent = 0
        for _ in range(100):
            for _ in range(100):
                sent += 1
                log.write({"transition": big, "search": sent})
            _wait_for(lambda n=sent: len(server.record.rows) == n, "drained the publisher")
            if server.dropped_clients:
                break
        assert server.dropped_clients == 1 and server.clients == 0
        assert pub.dropped == 0
        assert request(server.port, "/api/run")[0] == 200  # still serving the others
        stalled.close()


# ------------------------------------------------------------------ command line


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize("port", ["abc", "70000", "-1", "1.5"])
def test_a_bad_port_is_one_line_and_exit_2(
    port: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fake_run(tmp_path / "run")
    assert main(["view", str(tmp_path / "run"), "--port", port]) == EXIT_USAGE
    assert f"--port {port}" in _one_line(capsys)
    out = tmp_path / "out"
    assert main(["run", "shift_cop", "--out", str(out), "--live", port]) == EXIT_USAGE
    assert f"--live {port}" in _one_line(capsys)
    assert not out.exists()  # refused before the driver opened: nothing moved


def test_a_port_in_use_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fake_run(tmp_path / "run")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = str(taken.getsockname()[1])
        assert main(["view", str(tmp_path / "run"), "--port", port]) == EXIT_USAGE
        assert "in use" in _one_line(capsys)
        out = tmp_path / "out"
        assert main(["run", "shift_cop", "--out", str(out), "--live", port]) == EXIT_USAGE
        assert "in use" in _one_line(capsys)
        assert not out.exists()


def test_a_directory_that_is_not_a_run_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["view", str(tmp_path)]) == EXIT_USAGE
    assert "not a run directory" in _one_line(capsys)
    assert main(["view", str(tmp_path / "missing")]) == EXIT_USAGE
    assert "no such directory" in _one_line(capsys)


def test_a_bad_host_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fake_run(tmp_path)
    assert main(["view", str(tmp_path), "--host", "no such host.invalid"]) == EXIT_USAGE
    assert "not an address" in _one_line(capsys)


def test_ports() -> None:
    assert parse_port(None) == 0 and parse_port("0") == 0 and parse_port("8765") == 8765
    with pytest.raises(LiveError, match="from 1 to 65535"):
        parse_port("65536")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_proprio_view_serves_until_ctrl_c_or_sigterm(tmp_path: Path, sig: int) -> None:
    fake_run(tmp_path)
    proc = subprocess.Popen(
        [sys.executable, "-m", "proprio", "view", str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("live view: http://127.0.0.1:"), (line, proc.stderr.read())
        port = int(line.split()[2].rsplit(":", 1)[1].strip("/"))
        assert request(port, "/api/run")[0] == 200
    finally:
        proc.send_signal(sig)
        assert proc.wait() == 0, proc.stderr.read()


def test_an_event_the_view_cannot_show_is_reported_and_the_view_goes_on() -> None:
    pub = LivePublisher()
    with LiveServer(publisher=pub) as server:
        log = pub.logger(_NullLog())
        log.write({"transition": "a", "search": 1, "measurement": "not a measurement"})
        log.write({"transition": "a", "search": 2})
        _wait_for(lambda: len(server.record.rows) == 1, "took the good row")
        assert server.record.rows[0]["search"] == 2
        (fault,) = server.record.errors
        assert fault.startswith("search: AttributeError")
        payload = json.loads(request(server.port, "/api/run")[2])
        assert payload["errors"] == [fault]


def test_live_host_without_live_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main(["run", "shift_cop", "--out", str(out), "--live-host", "0.0.0.0"]) == EXIT_USAGE
    assert "only with --live" in _one_line(capsys)
    assert not out.exists()


def test_a_tree_the_view_cannot_read_never_stops_the_run(tmp_path: Path) -> None:
    pub = LivePublisher()

    def broken(tree) -> None:  # noqa: ANN001
        raise RuntimeError("a bug in the view")

    pub._publish_tree = broken  # type: ignore[method-assign]
    summary = fake_run(tmp_path, pub)
    assert summary["completed"] and pub.faults > 0
    record = RunRecord("live")
    for e in _drain(pub):
        record.apply(e)
    assert record.errors and record.errors[0] == "tree: RuntimeError: a bug in the view"
    assert len(record.rows) == summary["transitions"][0]["searches"]
