"""The live view's web server: aiohttp in its own thread, server-sent events to the page.

:class:`LiveServer` serves one page (``static/index.html``, its script and
the vendored uPlot) and a small read-only API:

- ``GET /api/run``: the whole :class:`~proprio.live.record.RunRecord` as JSON
  (for ``proprio view``, read again from the run directory at each request);
- ``GET /events`` (live only): a server-sent-event stream, ``init`` (the
  whole record) and then one message per change (``tree``, ``search``, ``statuses``,
  ``result``, ``transition``, ``frame``, ``stopping``, ``fault``, ``summary``,
  ``closed``);
- ``GET /frame.jpg`` (live only): the latest camera frame, tags outlined
  (:mod:`proprio.live.frames`), encoded once per frame in a worker thread;
- ``POST /api/stop`` (live only): with header ``X-Stop-Token`` equal to the
  token printed on the terminal, stops the run at its next tick as Ctrl-C
  does; without it (or with another) 403, and nothing changes.

The server thread drains the publisher every :data:`PUMP_INTERVAL_S`; each
browser has its own bounded queue, and one that stops reading is dropped
when it fills (its EventSource reconnects and starts over with ``init``).
Nothing here is ever awaited by the run.

Safe by default: bound to 127.0.0.1; while bound to a loopback address it
also refuses requests from any peer but 127.0.0.1/::1 and any ``Host``
header but the loopback names (a web page elsewhere cannot rebind a name to
127.0.0.1 and read the run).  Every response forbids framing, sniffing and
caching, and the page may load nothing from anywhere else (CSP).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import errno
import hmac
import ipaddress
import json
import secrets
import socket
import threading
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

from aiohttp import web

from proprio.live.errors import LiveError
from proprio.live.frames import annotated_jpeg, frame_image
from proprio.live.publisher import LivePublisher
from proprio.live.record import RunRecord, load_run_dir

__all__ = [
    "CLIENT_QUEUE_SIZE",
    "DEFAULT_HOST",
    "FRAME_INTERVAL_S",
    "HEARTBEAT_S",
    "PUMP_INTERVAL_S",
    "STOP_TOKEN_HEADER",
    "LiveServer",
]

#: Where the server listens unless told otherwise.
DEFAULT_HOST = "127.0.0.1"
#: How often the server thread drains the publisher (s): the page lags a search by at most this.
PUMP_INTERVAL_S = 0.1
#: Messages a browser may fall behind by before it is dropped (it reconnects with ``init``).
CLIENT_QUEUE_SIZE = 2_000
#: At most one new camera frame per this many seconds is announced to the page
#: (the robot moves quasi-statically; each frame costs the server ~4 ms to encode).
FRAME_INTERVAL_S = 1.0
#: An idle stream sends a comment this often (s), so a browser that left is noticed.
HEARTBEAT_S = 10.0
#: The header the Stop request carries the token in.
STOP_TOKEN_HEADER = "X-Stop-Token"
#: After the run, the page is given this long (s) to receive the last messages.
CLOSE_GRACE_S = 2.0
#: The peers a loopback-bound server answers.
_LOOPBACK_PEERS = frozenset({"127.0.0.1", "::1"})
_LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")
_SECURITY_HEADERS = {
    "Content-Security-Policy": (
        "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
        "img-src 'self' data: blob:; connect-src 'self'; frame-ancestors 'none'; "
        "base-uri 'none'; form-action 'none'"
    ),
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
}


def _static_dir() -> Path:
    return Path(str(resources.files("proprio.live") / "static"))


def _encode(kind: str, data: Any) -> bytes:
    """One server-sent event."""
    text = json.dumps(data, allow_nan=False, separators=(",", ":"))
    return f"event: {kind}\ndata: {text}\n\n".encode()


def _is_loopback(host: str) -> bool:
    try:
        infos = socket.getaddrinfo(host, None, proto=socket.IPPROTO_TCP)
    except (socket.gaierror, UnicodeError) as e:
        raise LiveError(f"--live-host {host!r}: not an address of this machine ({e})") from e
    return all(ipaddress.ip_address(info[4][0].split("%")[0]).is_loopback for info in infos)


class _Client:
    """One browser's stream: its queue and the task that writes it."""

    def __init__(self, task: asyncio.Task[Any], size: int):
        self.queue: asyncio.Queue[bytes] = asyncio.Queue(maxsize=size)
        self.task = task


class LiveServer:
    """Serve the page of a running run (``publisher``) or of a run directory (``run_dir``).

    ``start()`` binds (a bad host or a port in use raise
    :class:`~proprio.live.errors.LiveError` before anything else happens)
    and serves from a daemon thread; ``close()`` sends the last messages and
    stops it.  ``token`` (live only) is what Stop requires; by default a
    fresh random one.  ``client_queue_size``: messages a browser may fall
    behind by before it is dropped.
    """

    def __init__(
        self,
        *,
        publisher: LivePublisher | None = None,
        run_dir: Path | None = None,
        host: str = DEFAULT_HOST,
        port: int = 0,
        token: str | None = None,
        run_options: dict[str, Any] | None = None,
        client_queue_size: int = CLIENT_QUEUE_SIZE,
    ):
        if (publisher is None) == (run_dir is None):
            raise ValueError("give exactly one of publisher (live) or run_dir (view)")
        self.publisher = publisher
        self.run_dir = None if run_dir is None else Path(run_dir)
        self.host = host
        self.port = int(port)
        self.live = publisher is not None
        self.client_queue_size = int(client_queue_size)
        self.token = (token or secrets.token_urlsafe(12)) if self.live else None
        self.record = RunRecord("live", run_options=run_options)
        if self.run_dir is not None:
            self.record = load_run_dir(self.run_dir)  # not a run: fails before binding
        self.loopback = _is_loopback(host)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._runner: web.AppRunner | None = None
        self._clients: list[_Client] = []
        self._pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="proprio-frame")
        self._jpeg: tuple[int, bytes] | None = None
        self._jpeg_lock: asyncio.Lock | None = None
        self._frame_announced = 0
        self._frame_announced_t = -float("inf")
        self._worker_cpu_s = 0.0
        #: camera frames encoded for the page
        self.frames_encoded = 0
        self._pump_task: asyncio.Task[Any] | None = None
        #: browsers dropped for falling behind
        self.dropped_clients = 0

    # --- lifecycle ---------------------------------------------------------
    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self) -> LiveServer:
        ready: concurrent.futures.Future[int] = concurrent.futures.Future()
        self._thread = threading.Thread(
            target=self._serve, args=(ready,), name="proprio-live", daemon=True
        )
        self._thread.start()
        self.port = ready.result()
        return self

    def close(self, grace_s: float = CLOSE_GRACE_S) -> None:
        """Send what is left, give the browsers ``grace_s`` to read it, stop serving."""
        loop, thread = self._loop, self._thread
        if loop is None or thread is None or not thread.is_alive():
            return
        asyncio.run_coroutine_threadsafe(self._shutdown(grace_s), loop).result()
        loop.call_soon_threadsafe(loop.stop)
        thread.join()
        self._pool.shutdown(wait=True)

    def __enter__(self) -> LiveServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close(grace_s=0.0)

    def cpu_s(self) -> float:
        """CPU seconds the server's threads have used (the loop and the frame worker)."""
        return self.loop_cpu_s() + self._worker_cpu_s

    def loop_cpu_s(self) -> float:
        """CPU seconds of the server's event-loop thread (the stream, the record, HTTP)."""
        thread = self._thread
        if thread is None or thread.ident is None or not thread.is_alive():
            return 0.0
        try:
            return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))
        except (OSError, AttributeError):
            return 0.0

    @property
    def frame_cpu_s(self) -> float:
        """CPU seconds spent encoding camera frames (the worker thread)."""
        return self._worker_cpu_s

    @property
    def clients(self) -> int:
        """Browsers connected to the stream now."""
        return len(self._clients)

    # --- the server thread ---------------------------------------------------
    def _serve(self, ready: concurrent.futures.Future[int]) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)
        try:
            loop.run_until_complete(self._bind(ready))
        except BaseException as e:  # noqa: BLE001 - handed to the starting thread
            if not ready.done():
                ready.set_exception(e)
            loop.close()
            return
        try:
            loop.run_forever()
        finally:
            loop.run_until_complete(loop.shutdown_asyncgens())
            loop.close()

    async def _bind(self, ready: concurrent.futures.Future[int]) -> None:
        self._jpeg_lock = asyncio.Lock()
        app = web.Application(middlewares=[self._guard])
        app.on_response_prepare.append(self._headers)
        app.router.add_get("/", self._index)
        app.router.add_get("/api/run", self._run)
        if self.live:
            app.router.add_get("/events", self._events)
            app.router.add_get("/frame.jpg", self._frame)
            app.router.add_post("/api/stop", self._stop)
        app.router.add_static("/static/", _static_dir(), follow_symlinks=False)
        runner = web.AppRunner(app, access_log=None, handle_signals=False, shutdown_timeout=1.0)
        await runner.setup()
        site = web.TCPSite(runner, self.host, self.port)
        try:
            await site.start()
        except OSError as e:
            await runner.cleanup()
            raise self._bind_error(e) from e
        self._runner = runner
        port = next(
            (a[1] for a in runner.addresses if isinstance(a, tuple) and len(a) >= 2), self.port
        )
        if self.live:
            self._pump_task = asyncio.get_running_loop().create_task(self._pump())
        ready.set_result(int(port))

    def _bind_error(self, e: OSError) -> LiveError:
        where = f"{self.host}:{self.port}"
        if e.errno == errno.EADDRINUSE:
            return LiveError(
                f"port {self.port} on {self.host} is in use; choose another port, "
                f"or give none for a free one"
            )
        if e.errno == errno.EACCES:
            return LiveError(f"{where}: not allowed to listen there (ports below 1024 need root)")
        if e.errno == errno.EADDRNOTAVAIL:
            return LiveError(f"--live-host {self.host}: not an address of this machine")
        return LiveError(f"cannot listen on {where}: {e.strerror or e}")

    async def _shutdown(self, grace_s: float) -> None:
        if self._pump_task is not None:
            self._pump_task.cancel()
            self._pump_once()
            self._broadcast("closed", {"reason": "the run ended; `proprio view DIR` replays it"})
            deadline = time.monotonic() + grace_s
            while any(not c.queue.empty() for c in self._clients) and time.monotonic() < deadline:
                await asyncio.sleep(PUMP_INTERVAL_S)
        streams = [c.task for c in self._clients]
        for task in streams:
            task.cancel()
        await asyncio.gather(*streams, return_exceptions=True)
        if self._runner is not None:
            await self._runner.cleanup()

    async def _pump(self) -> None:
        while True:
            self._pump_once()
            await asyncio.sleep(PUMP_INTERVAL_S)

    def _pump_once(self) -> None:
        assert self.publisher is not None
        for event in self.publisher.drain():
            try:
                messages = self.record.apply(event)
                for kind, data in messages:
                    self._broadcast(kind, data)
            except Exception as e:  # noqa: BLE001 - a fault of the view must not stop it
                self.record.errors.append(f"{event.kind}: {type(e).__name__}: {e}")
                self._broadcast("fault", {"errors": self.record.errors[-3:]})
        self.record.dropped = self.publisher.dropped
        latest = self.publisher.latest_frame()
        now = time.monotonic()
        if (
            latest is not None
            and latest[0] != self._frame_announced
            and now - self._frame_announced_t >= FRAME_INTERVAL_S
        ):
            self._frame_announced, self._frame_announced_t = latest[0], now
            self.record.frame = {"n": latest[0], "t": float(getattr(latest[1], "t", 0.0))}
            self._broadcast("frame", self.record.frame)

    def _broadcast(self, kind: str, data: Any) -> None:
        if not self._clients:
            return
        message = _encode(kind, data)
        for client in list(self._clients):
            try:
                client.queue.put_nowait(message)
            except asyncio.QueueFull:
                # a browser that stopped reading: drop it, never wait for it
                self._clients.remove(client)
                client.task.cancel()
                self.dropped_clients += 1

    # --- safety ----------------------------------------------------------------
    @web.middleware
    async def _guard(
        self, request: web.Request, handler: Callable[[web.Request], Any]
    ) -> web.StreamResponse:
        if self.loopback:
            peer = request.transport.get_extra_info("peername") if request.transport else None
            address = str(peer[0]).split("%")[0] if peer else ""
            if address not in _LOOPBACK_PEERS:
                return web.Response(status=403, text="this live view answers 127.0.0.1 only\n")
            host = request.headers.get("Host")
            if host is not None and host not in self._allowed_hosts():
                return web.Response(status=403, text=f"unexpected Host header {host!r}\n")
        return await handler(request)

    def _allowed_hosts(self) -> set[str]:
        return {f"{name}:{self.port}" for name in _LOOPBACK_NAMES} | {f"{self.host}:{self.port}"}

    async def _headers(self, request: web.Request, response: web.StreamResponse) -> None:
        for key, value in _SECURITY_HEADERS.items():
            response.headers.setdefault(key, value)

    # --- handlers --------------------------------------------------------------
    async def _index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(_static_dir() / "index.html")

    async def _run(self, request: web.Request) -> web.Response:
        if self.run_dir is not None:
            self.record = await asyncio.get_running_loop().run_in_executor(
                self._pool, load_run_dir, self.run_dir
            )
            payload = self.record.payload()
        else:
            payload = self.record.payload(now=time.monotonic())
        return web.json_response(payload, dumps=lambda d: json.dumps(d, allow_nan=False))

    async def _events(self, request: web.Request) -> web.StreamResponse:
        response = web.StreamResponse(
            headers={"Content-Type": "text/event-stream", "X-Accel-Buffering": "no"}
        )
        await response.prepare(request)
        task = asyncio.current_task()
        assert task is not None
        client = _Client(task, self.client_queue_size)
        # everything so far, then the changes; both from the one loop thread, so none is lost
        client.queue.put_nowait(_encode("init", self.record.payload(now=time.monotonic())))
        self._clients.append(client)
        try:
            while True:
                try:
                    async with asyncio.timeout(HEARTBEAT_S):
                        message = await client.queue.get()
                except TimeoutError:
                    message = b": keep-alive\n\n"
                await response.write(message)
        except ConnectionResetError:
            pass  # the browser left
        finally:
            if client in self._clients:
                self._clients.remove(client)
        return response

    async def _frame(self, request: web.Request) -> web.Response:
        assert self.publisher is not None and self._jpeg_lock is not None
        latest = self.publisher.latest_frame()
        image = frame_image(latest[1]) if latest is not None else None
        if latest is None or image is None:
            return web.Response(status=404, text="no camera frame yet\n")
        async with self._jpeg_lock:
            if self._jpeg is None or self._jpeg[0] != latest[0]:
                tags = (self.record.rig or {}).get("tags", {})
                jpeg = await asyncio.get_running_loop().run_in_executor(
                    self._pool, self._encode_frame, image, tags
                )
                self._jpeg = (latest[0], jpeg)
            number, jpeg = self._jpeg
        return web.Response(
            body=jpeg, content_type="image/jpeg", headers={"X-Frame-Number": str(number)}
        )

    def _encode_frame(self, image: Any, tags: dict[str, int]) -> bytes:
        t0 = time.thread_time()
        try:
            return annotated_jpeg(image, tags)[0]
        finally:
            self._worker_cpu_s += time.thread_time() - t0
            self.frames_encoded += 1

    async def _stop(self, request: web.Request) -> web.Response:
        assert self.publisher is not None and self.token is not None
        given = request.headers.get(STOP_TOKEN_HEADER, "")
        if not hmac.compare_digest(given.encode(), self.token.encode()):
            return web.json_response(
                {"error": "Stop needs the token printed on the terminal"}, status=403
            )
        self.publisher.request_stop()
        self._broadcast("stopping", {"reason": "Stop pressed: the run stops at its next tick"})
        return web.json_response({"stopping": True})
