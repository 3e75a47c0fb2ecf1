"""The kiosk paused and starved keeps up: the real ``animesh kiosk`` process, its window full
screen on a virtual X display, a child (a python-osc peer sending OSCeleton frames at 30 Hz on
loopback) who walks up and is given a part; the process is stopped and resumed eight times
(SIGSTOP 0.9 s, SIGCONT 0.6 s) with a CPU hog on both cores, then the child raises an arm.
The creature must follow within 1 s of kiosk time.

What the creature does is read where an audience would read it: the kiosk's audience
WebSocket, whose frames carry the session time and every joint's skinning matrix. The joint
that moves furthest between the held pose and the new one is the part the child drives; the
lag runs from the first frame after the change to the first frame within a tenth of that
move of where the part comes to rest."""
from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from animesh.app.audience.protocol import FRAME_MAGIC, read_frame
from support.devtools import wait_until
from support.kiosk_runs import start_window_kiosk, window_kiosk_config

from test_kiosk_screens import free_port, status  # the kiosk tests' own helpers
from test_live_pauses import Performer

connect = pytest.importorskip("websockets.sync.client").connect
ConnectionClosed = pytest.importorskip("websockets.exceptions").ConnectionClosed

pytestmark = [pytest.mark.gl, pytest.mark.network, pytest.mark.slow]


class Watcher(threading.Thread):
    """An audience page without a browser: (monotonic receive time, session time, the
    translation of every joint's skinning matrix (J, 3)) of each frame received."""

    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.url = url
        self.frames: list[tuple[float, float, np.ndarray]] = []
        self.stop_evt = threading.Event()
        self.error: str | None = None

    def run(self) -> None:
        self.reconnects = 0
        while not self.stop_evt.is_set():
            try:
                with connect(self.url, max_size=None, open_timeout=30) as ws:
                    while not self.stop_evt.is_set():
                        try:
                            data = ws.recv(timeout=0.5)
                        except TimeoutError:
                            continue
                        if isinstance(data, bytes) and data[:4] == FRAME_MAGIC:
                            f = read_frame(data)
                            self.frames.append((time.monotonic(), f["t"], f["matrices"][:, :, 3].copy()))
            except ConnectionClosed:
                self.reconnects += 1  # as a page does: connect again
            except Exception as e:  # reported by the test, not lost in a thread
                self.error = f"{type(e).__name__}: {e}"
                return

    def since(self, mono: float) -> list:
        return [f for f in list(self.frames) if f[0] >= mono]


def test_the_kiosk_creature_follows_within_a_second_after_eight_pauses_under_load(xvfb, tmp_path):
    if shutil.which("Xvfb") is None:
        pytest.fail("Xvfb is not installed: `bash setup.sh --test` installs it")
    udp, http, aud = free_port(__import__("socket").SOCK_DGRAM), free_port(), free_port()
    cfg = window_kiosk_config(tmp_path, udp, http, aud)
    kiosk = start_window_kiosk(cfg, xvfb, tmp_path / "kiosk.stderr")
    peer = Performer(udp)
    watcher = Watcher(f"ws://127.0.0.1:{aud}/ws")
    hogs: list[subprocess.Popen] = []
    try:
        assert wait_until(lambda: status(http) is not None or kiosk.poll() is not None, timeout=180, step=0.3), \
            "the kiosk did not come up"
        assert kiosk.poll() is None, (tmp_path / "kiosk.stderr").read_text()
        peer.start()
        # The child walks up, holds the pose and is given a part.
        assert wait_until(lambda: (status(http) or {}).get("screen") == "performing" or kiosk.poll() is not None,
                          timeout=120, step=0.3), f"never chosen: {status(http)}"
        assert kiosk.poll() is None, (tmp_path / "kiosk.stderr").read_text()
        watcher.start()
        assert wait_until(lambda: len(watcher.frames) > 1 and watcher.frames[-1][1] - watcher.frames[0][1] > 2.0
                          or watcher.error is not None, timeout=120, step=0.2), watcher.error
        hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
        for _ in range(8):
            kiosk.send_signal(signal.SIGSTOP)
            time.sleep(0.9)   # the pause itself is what is tested
            kiosk.send_signal(signal.SIGCONT)
            time.sleep(0.6)
        held = list(watcher.frames)[-15:]
        peer.change(50.0)
        assert wait_until(lambda: peer.changed_at is not None, timeout=10)
        changed = peer.changed_at
        # Six seconds of kiosk time after the change, however long the machine takes.
        assert wait_until(lambda: len(a := watcher.since(changed)) > 1 and a[-1][1] - a[0][1] > 6.0
                          or watcher.error is not None or kiosk.poll() is not None, timeout=300, step=0.2), \
            watcher.error or (tmp_path / "kiosk.stderr").read_text()[-2000:]
        assert watcher.error is None, watcher.error
        assert kiosk.poll() is None, (tmp_path / "kiosk.stderr").read_text()[-2000:]
    finally:
        peer.stop_evt.set()
        watcher.stop_evt.set()
        for h in hogs:
            h.kill()
            h.wait()
        if kiosk.poll() is None:
            kiosk.send_signal(signal.SIGCONT)
            kiosk.terminate()
            try:
                kiosk.wait(30)
            except subprocess.TimeoutExpired:
                kiosk.kill()
                kiosk.wait()
        kiosk.log.close()
    events = [json.loads(line) for line in (tmp_path / "state" / "kiosk-state.jsonl").read_text().splitlines()]
    kinds = [e["event"] for e in events]
    assert "select" in kinds and "leave" not in kinds[kinds.index("select"):], kinds  # the child kept the part
    after = watcher.since(changed)
    a = np.mean([f[2] for f in held], axis=0)             # (J, 3) before
    b = np.mean([f[2] for f in after[-15:]], axis=0)      # where the part comes to rest
    joint = int(np.argmax(np.linalg.norm(b - a, axis=1)))
    moved = float(np.linalg.norm(b[joint] - a[joint]))
    assert moved > 0.05, "the arm raised did not move the creature"
    near = [f for f in after if np.linalg.norm(f[2][joint] - b[joint]) <= 0.1 * moved]
    lag = near[0][1] - after[0][1]
    print(f"\nkiosk lag after 8 pauses under a CPU hog: {lag:.3f} s kiosk time; part moved {moved:.3f} m; "
          f"{len(after)} frames in {after[-1][0] - changed:.1f} s after the change; {watcher.reconnects} reconnects")
    assert lag <= 1.0, (lag, moved)
