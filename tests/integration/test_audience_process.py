"""The audience server's own process: it ends with the engine's process however that ends
(``close()``, or ``kill -9`` of the engine), leaves nothing in /dev/shm, no descriptor open and
the port free; the frame goes through the shared memory (newest only, never torn); the
caption names the take and the performer's colour in the studio and the kiosk."""
from __future__ import annotations

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
from websockets.sync.client import connect

from animesh.app.audience.protocol import CAPTION_MAGIC, FRAME_MAGIC
from animesh.app.audience.publish import Audience, caption_of, source_performer
from animesh.app.audience.shared import SharedFrames
from animesh.benchmarks.audience_rig import LEFT, T0, ws_url

pytestmark = pytest.mark.network
WAIT = 60.0  # generous: the machine may be loaded
SHM = "/dev/shm"


def wait_for(cond, what: str, timeout: float = WAIT):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(0.02)
    pytest.fail(f"timed out waiting for {what}")


def gone(pid: int) -> bool:
    """The process has ended (a zombie waiting for init to reap it has ended too)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return True
    return state in ("Z", "X")


def port_refuses(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=5).close()
    except OSError:
        return True
    return False


def shm_entries() -> set[str]:
    return set(os.listdir(SHM)) if os.path.isdir(SHM) else set()


def shared_mappings(pid: int) -> list[str]:
    """The files ``pid`` maps shared (the ``s`` in its /proc maps)."""
    out = []
    with open(f"/proc/{pid}/maps") as f:
        for line in f:
            parts = line.split(None, 5)
            if len(parts) == 6 and parts[1][3] == "s":
                out.append(parts[5].strip())
    return out


def open_fds() -> set[str]:
    return {os.readlink(f"/proc/self/fd/{n}") for n in os.listdir("/proc/self/fd")
            if os.path.exists(f"/proc/self/fd/{n}")}


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_close_ends_the_server_process_and_leaves_nothing_behind():
    shm0, fds0 = shm_entries(), open_fds()
    aud = Audience("127.0.0.1:0")
    pid, port = aud.server_pid, aud.port
    assert pid is not None and pid != os.getpid() and not gone(pid)
    # the frames travel through a mapping with no name in /dev/shm
    maps = shared_mappings(pid)
    assert any("memfd:animesh-audience" in m or "(deleted)" in m for m in maps), maps
    assert not any(m.startswith(SHM) for m in maps), maps
    with connect(ws_url(aud.url), max_size=None) as ws:
        aud.server.publish_frame(1, FRAME_MAGIC + (1).to_bytes(4, "little") + b"x" * 100)
        wait_for(lambda: aud.stats()["clients"] == 1, "the viewer counted by the server process")
        assert aud.stats()["pid"] == pid
    aud.close()
    assert gone(pid) and port_refuses(port)
    assert not {e for e in shm_entries() - shm0 if "animesh" in e}
    assert open_fds() - fds0 == set(), "descriptors left open"


def test_a_server_process_that_dies_is_one_warning_and_the_engine_goes_on(caplog):
    caplog.set_level(logging.WARNING, logger="animesh.audience")
    aud = Audience("127.0.0.1:0")
    try:
        os.kill(aud.server_pid, signal.SIGKILL)
        frame = FRAME_MAGIC + (1).to_bytes(4, "little") + b"x" * 100
        wait_for(lambda: aud.server.publish_frame(1, frame) or "server process ended" in caplog.text,
                 "the warning that the server process ended")
        aud.server.set_caption({"character": "x", "take": None, "performer": None, "colour": None})
        for _ in range(100):  # publishing into a server that is gone neither raises nor waits
            aud.server.publish_frame(1, frame)
    finally:
        aud.close()
    lines = [r.getMessage() for r in caplog.records if "server process ended" in r.getMessage()]
    assert len(lines) == 1 and "\n" not in lines[0]


PARENT = """
import json, sys, time
from animesh.app.audience.publish import Audience
aud = Audience("127.0.0.1:0")
print(json.dumps({"server": aud.server_pid, "port": aud.port}), flush=True)
time.sleep(3600)
"""


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_the_server_process_does_not_outlive_its_parent_killed_with_sigkill():
    shm0 = shm_entries()
    parent = subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True)
    try:
        line = {}
        reader = threading.Thread(target=lambda: line.update(json.loads(parent.stdout.readline() or "{}")))
        reader.start()
        reader.join(timeout=WAIT * 2)
        assert line, "the parent did not start its audience"
        server, port = line["server"], line["port"]
        assert not gone(server) and not port_refuses(port)
        assert not any(m.startswith(SHM) for m in shared_mappings(server))
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=WAIT)
        wait_for(lambda: gone(server), "the server process to end after its parent")
        wait_for(lambda: port_refuses(port), "the port to be free")
        assert not {e for e in shm_entries() - shm0 if "animesh" in e}
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()


def test_the_shared_frame_is_the_newest_and_never_torn():
    """A writer thread publishing frames of one repeated byte each, a reader copying: every
    frame read is whole (one byte value throughout) and the frames read only move forward."""
    frames = SharedFrames(capacity=64 * 1024)
    reader = SharedFrames(os.dup(frames.fd), capacity=64 * 1024)
    stop = threading.Event()

    def write():
        n = 0
        while not stop.is_set():
            n += 1
            frames.write_frame(bytes([n % 251]) * (1000 + (n % 7) * 5000))

    w = threading.Thread(target=write, daemon=True)
    w.start()
    seen, last = 0, 0
    end = time.monotonic() + 2.0
    while time.monotonic() < end or seen < 50:
        seq, data = reader.read_frame()
        if data is None:
            continue
        assert seq >= last and data == data[:1] * len(data) and data[0] == seq % 251
        assert len(data) == 1000 + (seq % 7) * 5000
        seen += seq != last
        last = seq
    stop.set()
    w.join()
    assert reader.read_frame()[1] == bytes([frames.seq % 251]) * (1000 + (frames.seq % 7) * 5000)
    assert not frames.write_frame(b"x" * (64 * 1024 + 1))  # over the capacity: refused, not cut
    reader.close()
    frames.close()


def test_a_studio_caption_names_the_source_performing_in_the_studios_colour(small_squid):
    from animesh.app.session.core import Session
    from animesh.app.studio.panels import PERFORMER_RGB
    from animesh.systems.editing.log import EditLog

    s = Session()
    try:
        s.open_log(EditLog(small_squid))
        assert source_performer(s, PERFORMER_RGB) is None  # no source: nobody performs
        assert s.execute("source", {"stream": "walk", "loop": True})["ok"]
        assert s.execute("bind", {"pairs": [f"{LEFT}={','.join(T0)}"]})["ok"]
        assert s.execute("record_start")["ok"]
        cap = caption_of(s, source_performer(s, PERFORMER_RGB))
        assert cap["take"] == "recording take 1"
        assert cap["performer"] == s.source.name and cap["colour"] == "#%02x%02x%02x" % PERFORMER_RGB
        for _ in range(10):
            s.step()
        assert s.execute("record_stop")["ok"]
        assert caption_of(s, source_performer(s, PERFORMER_RGB))["take"] == s.character.takes[-1].name
    finally:
        s.close()


def test_a_kiosk_caption_names_the_child_performing_and_their_colour(tmp_path):
    from support.kiosk_runs import child, kiosk_config, run_plan

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    cfg = kiosk_config(tmp_path, audience={"listen": f"127.0.0.1:{port}"})
    captions: list[dict] = []
    performers: list[tuple] = []
    state = {}

    def on_frame(k):
        if "ws" not in state:
            state["ws"] = connect(ws_url(k.audience.url), max_size=None)
        for p in k.director.performers.values():
            performers.append((p.id, "#%02x%02x%02x" % tuple(p.colour)))
        try:
            while True:
                msg = state["ws"].recv(timeout=0.001)
                if msg[:4] == CAPTION_MAGIC:
                    captions.append(json.loads(msg[8:8 + int.from_bytes(msg[4:8], "little")]))
        except TimeoutError:
            pass

    k = run_plan(cfg, [child(1, 0.5, "up", play=6.0)], seconds=14.0, on_frame=on_frame)
    try:
        assert performers, "the simulated child never performed"
        named = [c for c in captions if c["performer"] is not None]
        assert named, captions
        assert {(c["performer"], c["colour"]) for c in named} <= set(performers)
        assert all(c["colour"] in {"#%02x%02x%02x" % tuple(rgb) for rgb in cfg.kiosk.colours} for c in named)
        assert any(c["take"] for c in captions), captions
    finally:
        state["ws"].close()
        k.close("test over", 0)
