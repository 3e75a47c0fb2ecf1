"""The audience server in a process of its own, so that the pages never share Python's GIL with
the engine: :class:`ServerProcess` in the engine's process, :func:`main` in the server's
(``python -m animesh.app.audience.process``, started by :class:`ServerProcess`).

What passes between them, all through descriptors the server process inherits (nothing named):

* the newest frame through :class:`~animesh.app.audience.shared.SharedFrames`: the engine
  writes it and wakes nobody (a wake-up would hand the CPU to the server in the middle of the
  engine's frame); the server, while a page watches, looks at it ``max_fps`` times a second and
  sends the newest frame only;
* the character (GLB) and the caption through the *control* pipe, written by a helper thread of
  the engine's process (a GLB of megabytes never waits in the frame), ``Q`` to stop;
* back: one JSON line per log record (re-logged in the engine's process under the same logger,
  so a kiosk's log has them) and, first, whether the port was bound; the server's figures
  through the shared memory (``stats()`` reads them without waiting).

The server process ends with its parent: the control pipe reads end-of-file when the engine's
process is gone, however it ended (``kill -9`` included), and the server process then closes
its connections and exits; it also checks that its parent is still the one that started it.
"""
from __future__ import annotations

import json
import logging
import os
import select
import signal
import struct
import subprocess
import sys
import threading
import time

from animesh.app.audience.server import AudienceServer
from animesh.app.audience.shared import FRAME_CAPACITY, SharedFrames

log = logging.getLogger("animesh.audience")

CONTROL_HEAD = struct.Struct("<cI")   # kind (b"C" character, b"T" caption, b"Q" stop), payload bytes
STATS_SECONDS = 0.1                   # how often the server process refreshes its figures
START_TIMEOUT = 120.0                 # seconds for the server process to bind (a loaded machine)
STOP_TIMEOUT = 10.0
PARENT_CHECK_SECONDS = 1.0
# The pages yield the CPU to the performance: on a machine with fewer free cores than busy
# processes, the engine's tick is scheduled before the server's sends (a frame a page gets a
# little later costs less than a tick over its budget).
SERVER_NICE = 10


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _read_exact(fd: int, n: int) -> bytes | None:
    """``n`` bytes from ``fd``, None at end-of-file."""
    parts, left = [], n
    while left:
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            return None
        parts.append(chunk)
        left -= len(chunk)
    return b"".join(parts)


class ServerProcess:
    """``ServerProcess(host, port, max_fps)``: the same calls as
    :class:`~animesh.app.audience.server.AudienceServer`, served by another process.
    :meth:`start` returns (host, port) bound or raises OSError; :meth:`publish_frame` (the
    engine's thread) never blocks; :meth:`set_character` and :meth:`set_caption` hand their
    bytes to a helper thread; :meth:`stats` reads the server's newest figures."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, max_fps: float = 60.0) -> None:
        self.host, self.port, self.max_fps = host, port, max_fps
        self.pid: int | None = None
        self._proc: subprocess.Popen | None = None
        self._frames: SharedFrames | None = None
        self._control_w = self._back_r = -1
        self._pending: dict[bytes, bytes] = {}
        self._cond = threading.Condition()
        self._stopping = False
        self._sender: threading.Thread | None = None
        self._relay: threading.Thread | None = None
        self._lost = False
        self._too_big_logged = False
        self._stats: dict = {}
        self._frame_lock = threading.Lock()  # publish_frame against stop() from another thread

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    # ------------------------------------------------------------------ life
    def start(self) -> tuple[str, int]:
        frames = SharedFrames()
        control_r, control_w = os.pipe()
        back_r, back_w = os.pipe()
        args = {"frames": frames.fd, "capacity": frames.capacity, "control": control_r,
                "back": back_w, "host": self.host, "port": self.port, "max_fps": self.max_fps,
                "parent": os.getpid()}
        try:
            proc = subprocess.Popen([sys.executable, "-m", "animesh.app.audience.process", json.dumps(args)],
                                    pass_fds=(frames.fd, control_r, back_w), stdin=subprocess.DEVNULL)
        except BaseException:
            for fd in (control_r, control_w, back_r, back_w):
                os.close(fd)
            frames.close()
            raise
        for fd in (control_r, back_w):  # the server process's ends
            os.close(fd)
        self._proc, self.pid, self._frames = proc, proc.pid, frames
        self._control_w, self._back_r = control_w, back_r
        back = os.fdopen(back_r, "rb", buffering=0, closefd=False)
        self._back = back
        try:
            ready = self._await_ready(back)
        except BaseException:
            self._shut(kill=True)
            raise
        self.host, self.port = ready["host"], ready["port"]
        self._stats = frames.read_stats() or {}
        self._relay = threading.Thread(target=self._relay_logs, name="animesh-audience-log", daemon=True)
        self._relay.start()
        self._sender = threading.Thread(target=self._send_loop, name="animesh-audience-send", daemon=True)
        self._sender.start()
        return self.host, self.port

    def _await_ready(self, back) -> dict:
        """The server process's first report: bound (host, port) or why not (OSError)."""
        end = time.monotonic() + START_TIMEOUT
        buf = b""
        while True:
            left = end - time.monotonic()
            if left <= 0 or not select.select([back], [], [], left)[0]:
                raise OSError(0, f"the server process did not start within {START_TIMEOUT:g} s")
            chunk = back.read(65536)
            if not chunk:
                raise OSError(0, f"the server process ended at its start (exit {self._proc.wait()})")
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                msg = json.loads(line)
                if "log" in msg:
                    _relog(msg["log"])
                elif "failed" in msg:
                    raise OSError(msg["failed"]["errno"], msg["failed"]["error"])
                elif "ready" in msg:
                    self._back_rest = buf
                    return msg["ready"]

    def _relay_logs(self) -> None:
        """The server process's log records, in this process's log (until it exits)."""
        buf = getattr(self, "_back_rest", b"")
        while True:
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                try:
                    _relog(json.loads(line)["log"])
                except (ValueError, KeyError, TypeError):
                    pass
            try:
                chunk = self._back.read(65536)
            except (OSError, ValueError):
                return
            if not chunk:  # it exited: told to, or not (then the pages wait for the next one)
                self._server_lost()
                return
            buf += chunk

    def _send_loop(self) -> None:
        """The character and the caption (the newest of each) down the control pipe; then Q."""
        while True:
            with self._cond:
                while not self._pending and not self._stopping:
                    self._cond.wait()
                if self._pending:
                    kind = b"C" if b"C" in self._pending else b"T"
                    body = self._pending.pop(kind)
                else:
                    kind, body = b"Q", b""
            try:
                _write_all(self._control_w, CONTROL_HEAD.pack(kind, len(body)) + body)
            except OSError:  # the server process is gone
                self._server_lost()
                return
            if kind == b"Q":
                return

    def _server_lost(self) -> None:
        proc = self._proc
        if not self._lost and not self._stopping:
            try:
                code = proc.wait(timeout=STOP_TIMEOUT) if proc is not None else "?"
            except subprocess.TimeoutExpired:
                code = "?"
            if not self._stopping:
                log.warning("audience: the server process ended (exit %s); the pages wait for the next one",
                            code)
        self._lost = True

    def stop(self) -> None:
        """Stop the server process (its pages then reconnect to the next one) and free it all."""
        if self._proc is None:
            return
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        if self._sender is not None:
            self._sender.join(timeout=STOP_TIMEOUT)
        self._shut(kill=False)

    def _shut(self, kill: bool) -> None:
        proc = self._proc
        self._stopping = True
        if self._control_w >= 0:  # end-of-file: the server process stops by itself
            os.close(self._control_w)
            self._control_w = -1
        try:
            proc.wait(timeout=0 if kill else STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        if self._relay is not None:
            self._relay.join(timeout=STOP_TIMEOUT)
        self._back.close()
        os.close(self._back_r)
        self._back_r = -1
        with self._frame_lock:
            self._frames.close()
            self._frames = None
        self._proc, self.pid = None, None

    # ------------------------------------------------------------------ from the engine
    def publish_frame(self, generation: int, data: bytes) -> None:
        """Make ``data`` (an AMF1 message) the newest frame. Never blocks (the lock is held
        that briefly by stop() too) and wakes nobody."""
        with self._frame_lock:
            self._publish(data)

    def _publish(self, data: bytes) -> None:
        if self._frames is None:
            return
        if not self._frames.write_frame(data):
            if not self._too_big_logged:
                self._too_big_logged = True
                log.warning("audience: a frame of %d bytes is over the %d the server takes: not sent",
                            len(data), FRAME_CAPACITY)
            return

    def _hand(self, kind: bytes, body: bytes) -> None:
        with self._cond:
            self._pending[kind] = body
            self._cond.notify_all()

    def set_character(self, generation: int, glb: bytes) -> None:
        self._hand(b"C", struct.pack("<I", generation) + glb)

    def set_caption(self, caption: dict) -> None:
        self._hand(b"T", json.dumps(caption, separators=(",", ":")).encode("utf-8"))

    def stats(self) -> dict:
        """The server process's figures (refreshed every STATS_SECONDS): those of
        AudienceServer.stats and ``pid``."""
        with self._frame_lock:
            if self._frames is not None:
                self._stats = self._frames.read_stats() or self._stats
        return dict(self._stats)


def _relog(record) -> None:
    level, name, message = record
    logging.getLogger(str(name)).log(int(level), "%s", message)


# ---------------------------------------------------------------------- the server's process
class _PipeHandler(logging.Handler):
    """Log records as JSON lines down the pipe back to the engine's process."""

    def __init__(self, fd: int) -> None:
        super().__init__(logging.INFO)
        self.fd = fd
        self.lock_write = threading.Lock()

    def emit(self, record: logging.LogRecord) -> None:
        message = record.getMessage()
        if record.exc_info and record.exc_info[1] is not None:  # one line: what went wrong, where
            e = record.exc_info[1]
            tb = e.__traceback__
            while tb is not None and tb.tb_next is not None:
                tb = tb.tb_next
            where = f" at {tb.tb_frame.f_code.co_filename}:{tb.tb_lineno}" if tb is not None else ""
            message += f": {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}{where}"
        line = json.dumps({"log": [record.levelno, record.name, message]}) + "\n"
        try:
            with self.lock_write:
                _write_all(self.fd, line.encode("utf-8"))
        except OSError:  # the engine's process is gone: nobody to tell
            pass


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is the engine's to handle: it stops us
    if hasattr(os, "nice"):
        try:
            os.nice(SERVER_NICE)
        except OSError:
            pass
    a = json.loads(argv[0])
    back = a["back"]
    handler = _PipeHandler(back)
    root = logging.getLogger("animesh.audience")
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    root.propagate = False

    def report(msg: dict) -> None:
        with handler.lock_write:
            _write_all(back, (json.dumps(msg) + "\n").encode())

    frames = SharedFrames(a["frames"], a["capacity"])
    server = AudienceServer(a["host"], a["port"], max_fps=a["max_fps"])
    try:
        host, port = server.start()
    except OSError as e:
        report({"failed": {"errno": e.errno or 0, "error": e.strerror or str(e)}})
        return 0
    control, parent = a["control"], a["parent"]
    poll = server.min_interval if server.min_interval > 0 else 0.001
    state = {"seq": 0, "stats": 0.0}

    def look() -> None:  # on the server's loop: the newest frame while a page watches; the figures
        now = time.monotonic()
        if server.viewers:
            seq = frames.newest_seq()
            if seq != state["seq"]:
                seq, data = frames.read_frame()
                if data is not None and len(data) >= 8:
                    state["seq"] = seq
                    server.publish_frame(int.from_bytes(data[4:8], "little"), data)
        if now - state["stats"] >= STATS_SECONDS:
            state["stats"] = now
            frames.write_stats({**server.stats(), "pid": os.getpid()})
        server.loop.call_later(poll if server.viewers else STATS_SECONDS, look)

    frames.write_stats({**server.stats(), "pid": os.getpid()})
    server.call_in_loop(look)
    report({"ready": {"host": host, "port": port}})
    why = "told to stop"
    while True:
        readable = select.select([control], [], [], PARENT_CHECK_SECONDS)[0]
        if os.getppid() != parent:
            why = "its parent is gone"
            break
        if not readable:
            continue
        head = _read_exact(control, CONTROL_HEAD.size)
        if head is None:
            why = "its parent is gone"
            break
        kind, n = CONTROL_HEAD.unpack(head)
        body = _read_exact(control, n) if n else b""
        if body is None or kind == b"Q":
            why = "told to stop" if kind == b"Q" else "its parent is gone"
            break
        if kind == b"C":
            server.set_character(int.from_bytes(body[:4], "little"), body[4:])
        elif kind == b"T":
            server.set_caption(json.loads(body))
    server.stop()
    log.debug("audience: the server process stops: %s", why)
    handler.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
