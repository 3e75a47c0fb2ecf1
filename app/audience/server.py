"""The audience server: the page over HTTP and the performance over a WebSocket, on one asyncio
loop; app.audience.process runs it in a process of its own, away from the engine's GIL.

``websockets`` (already a dependency for the Leap device) does both: its ``process_request``
hook answers plain GETs with the static page, so one port, one asyncio loop on one thread and
no web framework. The server is read-only: it serves files from the package and sends; a
client that sends anything is closed (1008), one that sends more than :data:`MAX_MESSAGE`
bytes is closed by websockets (1009), a handshake that is garbage or does not finish within
:data:`OPEN_TIMEOUT` s (slowloris) is dropped. Each is counted and logged on one line.

Whoever feeds it (the server process's reader of the shared frame) hands over the newest
frame with :meth:`AudienceServer.publish_frame` (a reference swap and, at most once per loop
turn, a wake-up: it never waits for the network).
On the loop, the newest frame goes out in one write per page (websockets' ``broadcast``, no
per-page task), at most ``max_fps`` times a second; a page whose socket still holds more than
:data:`SLOW_CLIENT_BYTES` unsent skips it, so a slow client skips frames, it never queues them.
"""
from __future__ import annotations

import asyncio
import logging
import mimetypes
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from animesh.app.audience.protocol import caption_message, character_message

log = logging.getLogger("animesh.audience")

STATIC = Path(__file__).resolve().parent / "static"
VENDOR_FILES = ("build/three.module.min.js", "examples/jsm/loaders/GLTFLoader.js",
                "examples/jsm/utils/BufferGeometryUtils.js", "examples/jsm/controls/OrbitControls.js")
MISSING_VENDOR = ("the audience page's three.js is not vendored (app/audience/static/vendor/ is missing): "
                  "run ./setup.sh with npm installed to fetch it")
MAX_MESSAGE = 1024          # bytes a client may send before it is closed (it should send none)
OPEN_TIMEOUT = 5.0          # seconds for an HTTP request / WebSocket handshake to complete
MAX_CLIENTS = 256
# A page busy drawing reads its socket late and its pong waits behind the frames it has not
# read (Chromium answers a ping only then), so pings keep the connection alive but never time
# it out: a page that takes no frame at all for STALLED_SECONDS is closed instead.
PING_INTERVAL, PING_TIMEOUT = 20.0, None
STALLED_SECONDS = 120.0
SLOW_CLIENT_BYTES = 16 * 1024  # a page with this much not yet taken by the kernel skips frames
WS_PATH = "/ws"
mimetypes.add_type("text/javascript", ".js")


def _connection_class(server: "AudienceServer"):
    """websockets' server connection, reporting a request that failed before it became a page
    (websockets drops those silently)."""
    from websockets.asyncio.server import ServerConnection

    class Connection(ServerConnection):
        async def handshake(self, *args, **kwargs) -> None:
            try:
                await super().handshake(*args, **kwargs)
            except asyncio.CancelledError:  # open_timeout: half a request and then nothing
                server.bad_request(self.remote_address, f"no whole request within {OPEN_TIMEOUT:g} s")
                raise
            exc = self.protocol.handshake_exc
            if self.request is None or exc is not None:
                cause = exc.__cause__ if exc is not None and exc.__cause__ is not None else exc
                server.bad_request(self.remote_address, f"{type(cause).__name__}: {cause}" if cause else
                                   "closed before a whole request")

    return Connection


def vendor_missing() -> list[str]:
    """The three.js files the page loads that are not there (empty when vendored)."""
    return [f for f in VENDOR_FILES if not (STATIC / "vendor" / f).is_file()]


@dataclass(eq=False)
class _Client:
    ws: object
    address: str
    connected: float = field(default_factory=time.monotonic)
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    generation: int = -1
    frames: int = 0
    skipped: int = 0
    frame_bytes: int = 0
    stuck_since: float | None = None


class AudienceServer:
    """``AudienceServer(host, port, max_fps)``; :meth:`start` binds (port 0: a free one) and
    serves on its own thread until :meth:`stop`. :meth:`set_character` and
    :meth:`set_caption` may be called from any thread; :meth:`publish_frame` from the engine's."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, max_fps: float = 60.0) -> None:
        self.host, self.port = host, port
        self.min_interval = 1.0 / max_fps if max_fps > 0 else 0.0
        self.counters = {"connections": 0, "closed_sent_data": 0, "closed_too_big": 0, "bad_requests": 0,
                         "refused_full": 0, "closed_stalled": 0, "disconnects": 0, "static_served": 0}
        self._clients: set[_Client] = set()
        self._frame: tuple | None = None        # (seq, generation, bytes): replaced, never queued
        self._seq = 0
        self._character: tuple | None = None    # (generation, AMC1 bytes)
        self._caption: bytes | None = None
        self._wake_pending = False
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._stopped: asyncio.Event | None = None
        self._timer: asyncio.TimerHandle | None = None
        self._sent_seq = -1
        self._last_sent = 0.0
        self._gone_bytes = 0                    # frame bytes of clients that left (for the totals)

    # ------------------------------------------------------------------ life
    def start(self) -> tuple[str, int]:
        """Bind and serve; returns (host, port) actually bound. Raises OSError when it cannot bind."""
        missing = vendor_missing()
        if missing:
            log.warning("audience: %s", MISSING_VENDOR)
        ready = threading.Event()
        failure: list[BaseException] = []

        def main() -> None:
            loop = asyncio.new_event_loop()
            self._loop = loop
            try:
                loop.run_until_complete(self._serve(ready))
            except BaseException as e:  # a bind error: start() raises it in the caller's thread
                failure.append(e)
                ready.set()
            finally:
                loop.close()

        self._thread = threading.Thread(target=main, name="animesh-audience", daemon=True)
        self._thread.start()
        ready.wait()
        if failure:
            self._thread.join()
            raise failure[0]
        return self.host, self.port

    async def _serve(self, ready: threading.Event) -> None:
        from websockets.asyncio.server import serve

        self._stopped = asyncio.Event()
        wslog = logging.getLogger("animesh.audience.ws")
        wslog.setLevel(logging.INFO)  # websockets logs a failed handshake at INFO: the filter counts it
        wslog.addFilter(self._log_filter)
        async with serve(self._client, self.host, self.port, process_request=self._http,
                         create_connection=_connection_class(self),
                         max_size=MAX_MESSAGE, open_timeout=OPEN_TIMEOUT, ping_interval=PING_INTERVAL,
                         ping_timeout=PING_TIMEOUT,
                         close_timeout=2, write_limit=64 * 1024, compression=None, logger=wslog,
                         server_header="animesh-audience") as server:
            self.port = server.sockets[0].getsockname()[1]
            ready.set()
            await self._stopped.wait()
            server.close(close_connections=True)
        wslog.removeFilter(self._log_filter)

    def stop(self) -> None:
        """Close every connection and the port (a page then reconnects to the next server)."""
        loop, thread = self._loop, self._thread
        if loop is None or thread is None or not thread.is_alive():
            return
        loop.call_soon_threadsafe(self._stopped.set)
        thread.join(timeout=10)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    @property
    def viewers(self) -> int:
        """Pages connected now."""
        return len(self._clients)

    @property
    def loop(self) -> asyncio.AbstractEventLoop | None:
        return self._loop

    def call_in_loop(self, fn) -> None:
        """Run ``fn()`` on the server's loop (from any thread)."""
        if self._loop is not None:
            self._loop.call_soon_threadsafe(fn)

    # ------------------------------------------------------------------ from the feeder
    def publish_frame(self, generation: int, data: bytes) -> None:
        """Make ``data`` (an AMF1 message for ``generation``) the newest frame. Never blocks."""
        self._seq += 1
        self._frame = (self._seq, generation, data)
        loop = self._loop
        if not self._wake_pending and loop is not None and self._clients:
            self._wake_pending = True
            try:
                loop.call_soon_threadsafe(self._frame_due)
            except RuntimeError:  # the loop is closing
                pass

    def set_character(self, generation: int, glb: bytes) -> None:
        self._character = (generation, character_message(generation, glb))
        self._wake_clients()

    def set_caption(self, caption: dict) -> None:
        self._caption = caption_message(caption)
        self._wake_clients()

    def _wake_clients(self) -> None:
        loop = self._loop
        if loop is not None:
            try:
                loop.call_soon_threadsafe(lambda: [c.wake.set() for c in self._clients])
            except RuntimeError:
                pass

    def _frame_due(self) -> None:
        """On the loop: send the newest frame now, or when ``max_fps`` allows (one timer)."""
        self._wake_pending = False
        if self._timer is not None:
            return
        wait = self._last_sent + self.min_interval - time.monotonic()
        if wait > 0:
            self._timer = self._loop.call_later(wait, self._send_frame)
        else:
            self._send_frame()

    def _send_frame(self) -> None:
        """The newest frame to every page that has its character and room in its buffer: one
        write each (websockets' broadcast), no awaiting; a page still behind skips it."""
        from websockets.asyncio.server import broadcast

        self._timer = None
        fr = self._frame
        if fr is None or fr[0] == self._sent_seq:
            return
        seq, gen, data = fr
        self._sent_seq, self._last_sent = seq, time.monotonic()
        ready = []
        for c in self._clients:
            if c.generation != gen:
                continue
            transport = c.ws.transport
            if transport is None or transport.get_write_buffer_size() > SLOW_CLIENT_BYTES:
                c.skipped += 1
                if c.stuck_since is None:
                    c.stuck_since = self._last_sent
                elif self._last_sent - c.stuck_since > STALLED_SECONDS and transport is not None:
                    self.counters["closed_stalled"] += 1
                    log.warning("audience: closed %s: it took no frame for %.0f s", c.address, STALLED_SECONDS)
                    transport.abort()
                continue
            c.stuck_since = None
            ready.append(c.ws)
            c.frames += 1
            c.frame_bytes += len(data)
        if ready:
            broadcast(ready, data)

    # ------------------------------------------------------------------ figures
    def stats(self) -> dict:
        """Clients now, frame bytes per client per second (mean over the clients connected, each
        over its own connection time), frames sent and skipped (a slow client), the counters."""
        now = time.monotonic()
        clients = list(self._clients)
        rates = [c.frame_bytes / max(now - c.connected, 1e-3) for c in clients]
        return {"clients": len(clients),
                "frame_bytes_per_client_per_s": round(sum(rates) / len(rates), 1) if rates else 0.0,
                "frames_sent": sum(c.frames for c in clients), "frames_skipped": sum(c.skipped for c in clients),
                "frame_bytes_total": self._gone_bytes + sum(c.frame_bytes for c in clients), **self.counters}

    # ------------------------------------------------------------------ the loop's side
    def bad_request(self, peer, why: str) -> None:
        """A connection that never became a page (garbage, a stalled request): counted, one line."""
        self.counters["bad_requests"] += 1
        where = f"{peer[0]}:{peer[1]}" if peer else "?"
        log.warning("audience: dropped %s, its request failed: %s", where, why.splitlines()[0] if why else "?")

    @staticmethod
    def _log_filter(record: logging.LogRecord) -> bool:
        """websockets' own records below a warning stay out of the log (each client is
        logged once, by this module)."""
        return record.levelno >= logging.WARNING

    def _http(self, connection, request):
        path = request.path.split("?", 1)[0]
        if path == WS_PATH:
            if len(self._clients) >= MAX_CLIENTS:
                self.counters["refused_full"] += 1
                log.warning("audience: refused a client: %d are watching already", MAX_CLIENTS)
                return connection.respond(503, "too many viewers\n")
            return None
        if path == "/favicon.ico":
            return connection.respond(204, "")
        if request.headers.get("Upgrade"):
            return connection.respond(404, "the performance is at /ws\n")
        if path in ("/", "/index.html") and vendor_missing():
            return connection.respond(503, MISSING_VENDOR + "\n")
        rel = "index.html" if path == "/" else path.lstrip("/")
        file = (STATIC / rel).resolve()
        if not file.is_relative_to(STATIC) or not file.is_file():
            return connection.respond(404, "not found\n")
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        self.counters["static_served"] += 1
        kind = mimetypes.guess_type(file.name)[0] or "application/octet-stream"
        body = file.read_bytes()
        headers = Headers([("Content-Type", kind + ("; charset=utf-8" if kind.startswith("text/") else "")),
                           ("Content-Length", str(len(body))), ("Cache-Control", "no-cache"),
                           ("Connection", "close")])
        return Response(200, "OK", headers, body)

    async def _client(self, ws) -> None:
        from websockets.exceptions import ConnectionClosed

        peer = ws.remote_address
        c = _Client(ws=ws, address=f"{peer[0]}:{peer[1]}" if peer else "?")
        self.counters["connections"] += 1
        self._clients.add(c)
        reader = asyncio.create_task(self._refuse_input(ws, c))
        try:
            await self._send(ws, c, reader)
        except ConnectionClosed:
            pass
        finally:
            reader.cancel()
            self._clients.discard(c)
            self._gone_bytes += c.frame_bytes
            self.counters["disconnects"] += 1
            rc = ws.close_code if ws.close_code is not None else "-"
            log.info("audience: %s left after %.1f s (close %s), %d frames sent, %d skipped", c.address,
                     time.monotonic() - c.connected, rc, c.frames, c.skipped)

    async def _refuse_input(self, ws, c: _Client) -> None:
        """Read-only: the first message from a page closes it."""
        from websockets.exceptions import ConnectionClosed, PayloadTooBig

        try:
            await ws.recv()
        except PayloadTooBig:
            self.counters["closed_too_big"] += 1
            log.warning("audience: closed %s: sent a message over %d bytes", c.address, MAX_MESSAGE)
            return
        except ConnectionClosed as e:
            if e.rcvd is not None and e.rcvd.code == 1009 or (e.sent is not None and e.sent.code == 1009):
                self.counters["closed_too_big"] += 1
                log.warning("audience: closed %s: sent a message over %d bytes", c.address, MAX_MESSAGE)
            return
        self.counters["closed_sent_data"] += 1
        log.warning("audience: closed %s: it sent data to a read-only view", c.address)
        await ws.close(1008, "read-only")

    async def _send(self, ws, c: _Client, reader: asyncio.Task) -> None:
        """The character (again after each edit) and the caption; frames go by broadcast."""
        caption = None
        while not reader.done():
            c.wake.clear()
            ch = self._character
            if ch is not None and ch[0] != c.generation:
                await ws.send(ch[1])
                c.generation = ch[0]
                continue
            if self._caption is not None and self._caption is not caption:
                caption = self._caption
                await ws.send(caption)
                continue
            waiter = asyncio.ensure_future(c.wake.wait())
            await asyncio.wait((waiter, reader), return_when=asyncio.FIRST_COMPLETED)
            waiter.cancel()
