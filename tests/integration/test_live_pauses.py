"""A live session paused and starved keeps up: after the engine process is stopped and resumed
eight times (SIGSTOP 0.9 s, SIGCONT 0.6 s), with and without a CPU hog on both cores, the
creature follows the performer's next pose change within 1 s of engine time.

The engine (tests/support/live_lag_engine.py) ticks a Session by the wall clock, as the kiosk
does; a python-osc peer in this process sends OSCeleton frames at 30 Hz on loopback. The lag is
read from the engine's own per-frame record (engine time and tentacle tip): from the first
engine frame after the pose changed to the first frame whose tip is at the new pose."""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

udp_client = pytest.importorskip("pythonosc.udp_client")

from support.devtools import wait_until  # noqa: E402

ENGINE = Path(__file__).resolve().parent.parent / "support" / "live_lag_engine.py"
BODY = {"head": (0.0, 1.65, 2.0), "neck": (0.0, 1.45, 2.0), "torso": (0.0, 1.2, 2.0),
        "r_shoulder": (-0.18, 1.4, 2.0), "r_elbow": (-0.46, 1.4, 2.0), "r_hand": (-0.79, 1.42, 2.0),
        "l_hip": (0.1, 0.95, 2.0), "r_hip": (-0.1, 0.95, 2.0), "l_knee": (0.1, 0.53, 2.0),
        "r_knee": (-0.1, 0.53, 2.0), "l_foot": (0.1, 0.1, 2.05), "r_foot": (-0.1, 0.1, 2.05)}


def pose(angle_deg: float) -> dict:
    """The body with the left arm raised ``angle_deg`` above horizontal (elbow a little bent)."""
    a = math.radians(angle_deg)
    sx, sy, z = 0.18, 1.4, 2.0
    j = dict(BODY)
    j["l_shoulder"] = (sx, sy, z)
    ex, ey = sx + 0.28 * math.cos(a), sy + 0.28 * math.sin(a)
    j["l_elbow"] = (ex, ey, z)
    j["l_hand"] = (ex + 0.33 * math.cos(a + 0.3), ey + 0.33 * math.sin(a + 0.3), z)
    return j


class Performer(threading.Thread):
    """Sends the current pose at 30 Hz; ``angle`` changes it; ``changed_at`` the monotonic time
    of the first frame sent with the new angle."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.client = udp_client.SimpleUDPClient("127.0.0.1", port)
        self.angle = -40.0
        self.changed_at: float | None = None
        self._new = None
        self.stop_evt = threading.Event()

    def change(self, angle: float) -> None:
        self._new = angle

    def run(self) -> None:
        self.client.send_message("/new_user", [1])
        k, t0 = 0, time.monotonic()
        while not self.stop_evt.is_set():
            if self._new is not None:
                self.angle, self._new = self._new, None
                self.changed_at = time.monotonic()
            try:
                for name, (x, y, z) in pose(self.angle).items():
                    self.client.send_message("/joint", [name, 1, float(x), float(y), float(z)])
            except OSError:
                pass  # nobody listens yet (ICMP refused): keep sending
            k += 1
            self.stop_evt.wait(max(t0 + k / 30.0 - time.monotonic(), 0.0))


def records(path: Path) -> np.ndarray:
    rows = []
    for line in path.read_text().splitlines():
        parts = line.split()
        if len(parts) == 6:
            rows.append([float(v) for v in parts])
    return np.array(rows).reshape(-1, 6)


def engine_seconds_since(r: np.ndarray, mono: float) -> float:
    """Engine seconds from the first frame at or after monotonic time ``mono`` to the last."""
    after = r[r[:, 0] >= mono]
    return float(after[-1, 1] - after[0, 1]) if len(after) else 0.0


def free_port() -> int:
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def measure_lag(tmp_path: Path, hog: bool, pauses: int = 8, window: float = 12.0) -> dict:
    """Run the paused session; returns the lag (engine seconds; inf when the tip had not
    reached the new pose ``window`` engine seconds after the change) and how far it moved."""
    out = tmp_path / "frames.txt"
    port = free_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    engine = subprocess.Popen([sys.executable, str(ENGINE), str(port), str(out)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peer = Performer(port)
    hogs: list[subprocess.Popen] = []
    try:
        peer.start()
        assert wait_until(lambda: out.exists() and "ready" in out.read_text() or engine.poll() is not None,
                          timeout=300, step=0.2), "the engine never got ready"
        assert engine.poll() is None, engine.stderr.read().decode()
        # The pose is held: wait for two engine seconds of it.
        assert wait_until(lambda: len(r := records(out)) > 1 and r[-1, 1] - r[0, 1] > 2.0, timeout=120, step=0.2)
        if hog:
            hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
        for _ in range(pauses):
            engine.send_signal(signal.SIGSTOP)
            time.sleep(0.9)   # the pause itself is what is tested
            engine.send_signal(signal.SIGCONT)
            time.sleep(0.6)
        held = records(out)
        peer.change(50.0)
        assert wait_until(lambda: peer.changed_at is not None, timeout=10)
        changed = peer.changed_at
        # Wait for ``window`` s of engine time after the change, however long the machine takes.
        assert wait_until(lambda: engine_seconds_since(records(out), changed) > window, timeout=300, step=0.2)
    finally:
        peer.stop_evt.set()
        for h in hogs:
            h.kill()
            h.wait()
        engine.kill()
        engine.wait()
    r = records(out)
    after = r[r[:, 0] >= changed]
    e0 = after[0, 1]
    a_tip = held[-30:, 2:5].mean(axis=0)
    # Where the new pose puts the tip: where it rests at the end of the window (a creature
    # still frozen then has not moved at all: lag inf).
    b_tip = after[-30:, 2:5].mean(axis=0)
    moved = float(np.linalg.norm(b_tip - a_tip))
    near = np.linalg.norm(after[:, 2:5] - b_tip, axis=1) <= 0.1 * moved
    e1 = after[np.argmax(near), 1] if moved > 0.05 else np.inf
    return {"lag": float(e1 - e0), "moved": moved, "dropped": float(r[-1, 5])}


@pytest.mark.slow
@pytest.mark.parametrize("hog", [False, True], ids=["idle", "cpu-hog"])
def test_the_creature_follows_within_a_second_after_eight_pauses(tmp_path, hog):
    m = measure_lag(tmp_path, hog)
    print(f"\nlag after 8 pauses ({'hog' if hog else 'idle'}): {m['lag']:.3f} s engine time; "
          f"tip moved {m['moved']:.3f} m; engine time skipped {m['dropped']:.2f} s")
    assert m["moved"] > 0.05  # the pose change reached the creature at all
    assert m["lag"] <= 1.0, m
