"""A live session with the audience server for the audience benchmark and tests: the engine
on its own thread at the wall clock's pace (as ``animesh session --realtime`` runs it), commands
handed to it between ticks, the time of every tick (step + publish) kept; Chromium found and
started for Playwright; a swarm of WebSocket viewers in another process.

``python -m animesh.benchmarks.audience_rig viewers WS_URL N SECONDS NICE`` runs the swarm and
prints one JSON line: frames and bytes each viewer received."""
from __future__ import annotations

import json
import os
import queue
import shutil
import subprocess
import sys
import threading
import time
from concurrent.futures import Future

from animesh.app.audience.publish import Audience, scene_camera
from animesh.app.session.core import Session
from animesh.scenes.scene_cache import squid
from animesh.systems.editing.log import EditLog

T0 = [f"tentacle0_{k}" for k in range(12)]
LEFT = "LeftArm,LeftForeArm,LeftHand"
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
                 "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
                 "--disable-backgrounding-occluded-windows"]


def chromium_path() -> str | None:
    """Debian's chromium (or $ANIMESH_CHROMIUM), None when absent."""
    for p in (os.environ.get("ANIMESH_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium")):
        if p and os.path.isfile(p) and os.access(p, os.X_OK):
            return p
    return None


def launch_chromium(playwright):
    """A headless Chromium (WebGL through SwiftShader) from Playwright's driver, no download."""
    return playwright.chromium.launch(executable_path=chromium_path(), args=CHROMIUM_ARGS)


def squid_session(vertices: int = 2000):
    """A Session with a squid whose left tentacle the CMU walk's left arm drives (looping), in
    place: root motion off, so the squid stays in the page's fixed camera (the walk's travel
    would carry it out of view for part of each loop)."""
    s = Session()
    s.open_log(EditLog(squid(vertices)))
    for do, args in (("source", {"stream": "walk", "loop": True, "root_motion": "off"}), ("bind", {"pairs": [f"{LEFT}={','.join(T0)}"]})):
        entry = s.execute(do, args)
        if not entry["ok"]:
            raise RuntimeError(f"{do}: {entry['error']}")
    return s


class LiveRig:
    """``LiveRig(session, listen="127.0.0.1:0")``: :meth:`start` runs the engine thread;
    :meth:`execute` runs a command between two ticks and returns its entry; ``tick_seconds``
    holds each tick's step + publish time; :meth:`restart_server` stops the audience server
    and starts a new one on the same port (a restarted session)."""

    def __init__(self, session, listen="127.0.0.1:0", camera: bool = True, performer: tuple | None = None) -> None:
        self.session = session
        self.performer = performer  # (name, (r, g, b)) for the caption, as a kiosk names a child
        self.audience = Audience(listen)
        self.camera = camera
        self.tick_seconds: list[float] = []
        self._commands: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    @property
    def url(self) -> str:
        return self.audience.url

    def start(self) -> "LiveRig":
        self._thread = threading.Thread(target=self._run, name="audience-rig-engine", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        s = self.session
        try:
            start = time.monotonic() - s.time
            while not self._stop.is_set():
                while not self._commands.empty():
                    do, args, fut = self._commands.get()
                    fut.set_result(s.execute(do, args))
                t0 = time.perf_counter()
                s.step()
                self.audience.publish(s, camera=scene_camera(s.character) if self.camera else None,
                                      performer=self.performer)
                self.tick_seconds.append(time.perf_counter() - t0)
                wait = start + s.time - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                elif wait < -0.5:  # far behind (a loaded machine): do not race to catch up
                    start = time.monotonic() - s.time
        except BaseException as e:  # the test reads it
            self.error = e

    def execute(self, do: str, args: dict | None = None, timeout: float = 60.0) -> dict:
        fut: Future = Future()
        self._commands.put((do, args or {}, fut))
        return fut.result(timeout=timeout)

    def restart_server(self) -> None:
        port = self.audience.port
        old = self.audience
        old.close()
        self.audience = Audience(("127.0.0.1", port))

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=30)
        self.audience.close()
        self.session.close()


def ws_url(http_url: str) -> str:
    return http_url.replace("http://", "ws://", 1).rstrip("/") + "/ws"


async def _viewers(url: str, n: int, seconds: float) -> list[dict]:
    import asyncio

    from websockets.asyncio.client import connect

    async def one() -> dict:
        got = {"frames": 0, "bytes": 0}
        try:
            async with connect(url, max_size=None, compression=None) as ws:
                end = time.monotonic() + seconds
                while True:
                    left = end - time.monotonic()
                    if left <= 0:
                        break
                    try:
                        msg = await asyncio.wait_for(ws.recv(), left)
                    except TimeoutError:
                        break
                    if msg[:4] == b"AMF1":
                        got["frames"] += 1
                        got["bytes"] += len(msg)
        except OSError as e:
            got["error"] = str(e)
        return got

    return await asyncio.gather(*(one() for _ in range(n)))


def viewers_process(http_url: str, n: int, seconds: float, nice: int = 0) -> subprocess.Popen:
    """``n`` WebSocket viewers for ``seconds`` in another process (stdout: one JSON line), at
    scheduling priority ``nice`` (19: they take only CPU the engine leaves, as viewers on
    their own machines would)."""
    return subprocess.Popen([sys.executable, "-m", "animesh.benchmarks.audience_rig", "viewers", ws_url(http_url),
                             str(n), str(seconds), str(int(nice))], stdout=subprocess.PIPE, text=True)


if __name__ == "__main__" and len(sys.argv) == 6 and sys.argv[1] == "viewers":
    import asyncio

    if int(sys.argv[5]):
        os.nice(int(sys.argv[5]))
    print(json.dumps(asyncio.run(_viewers(sys.argv[2], int(sys.argv[3]), float(sys.argv[4])))), flush=True)
