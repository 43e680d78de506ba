"""``proprio run --live`` and ``proprio view``: start the server, say where, clean up.

The command layer calls :func:`live_session` around a run and
:func:`serve_view` for a run directory; both check their input first (a bad
port, a port in use, a directory that is not a run: one
:class:`~proprio.live.errors.LiveError` line, exit status 2, before any
robot moves).
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

from proprio.live.errors import LiveError

__all__ = ["MAX_PORT", "live_session", "parse_port", "serve_view"]

#: The largest TCP port.
MAX_PORT = 65_535
#: Where the live view listens unless told otherwise (``--live-host``).
DEFAULT_LIVE_HOST = "127.0.0.1"


def parse_port(text: str | int | None, option: str = "--live") -> int:
    """A port from the command line; 0 (or none) means a free one."""
    if text is None:
        return 0
    try:
        port = int(str(text).strip(), 10)
    except ValueError:
        port = -1
    if not 0 <= port <= MAX_PORT:
        raise LiveError(
            f"{option} {text!s}: a port is a whole number from 1 to {MAX_PORT} "
            f"(none or 0: a free port)"
        )
    return port


def _server_class() -> Any:
    try:
        from proprio.live.server import LiveServer
    except ImportError as e:  # the optional extra is missing
        raise LiveError(
            f"the live view needs its web server ({e.name}): pip install 'proprio[live]'"
        ) from e
    return LiveServer


def _announce(server: Any, out: TextIO) -> None:
    line = f"live view: {server.url}"
    if server.token:
        line += f"  (Stop token: {server.token})"
    print(line, file=out, flush=True)
    if not server.loopback:
        print(
            f"live view: listening on {server.host}, not only this machine: whoever reaches "
            f"it sees the run (Stop still needs the token)",
            file=out,
            flush=True,
        )


@contextmanager
def live_session(
    port: str | int | None,
    host: str,
    *,
    run_options: Mapping[str, Any] | None = None,
    out: TextIO | None = None,
) -> Iterator[Any]:
    """A :class:`~proprio.live.publisher.LivePublisher` served on ``host:port`` for
    the body of the ``with`` (None when ``port`` is None: no live view)."""
    if port is None:
        if host != DEFAULT_LIVE_HOST:
            raise LiveError(f"--live-host {host}: only with --live")
        yield None
        return
    number = parse_port(port)
    server_class = _server_class()
    from proprio.live.publisher import LivePublisher

    publisher = LivePublisher()
    server = server_class(
        publisher=publisher, host=host, port=number, run_options=dict(run_options or {})
    ).start()
    _announce(server, out or sys.stdout)
    try:
        yield publisher
    finally:
        server.close()


def serve_view(
    run_dir: Path,
    port: str | int | None,
    host: str,
    *,
    out: TextIO | None = None,
    until: threading.Event | None = None,
) -> int:
    """Serve the page of a recorded run until Ctrl-C or SIGTERM (or ``until`` is set)."""
    number = parse_port(port, "--port")
    server = _server_class()(run_dir=Path(run_dir), host=host, port=number).start()
    stream = out or sys.stdout
    _announce(server, stream)
    print("live view: Ctrl-C ends it", file=stream, flush=True)
    done = until or threading.Event()
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, lambda *_: done.set())
    try:
        done.wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.close(grace_s=0.0)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return 0
