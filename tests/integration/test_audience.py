"""The audience server against real peers on loopback: WebSocket clients (websockets), raw
sockets that send garbage or stall, plain HTTP. The browser itself: test_audience_browser.py."""
from __future__ import annotations

import http.client
import json
import logging
import shutil
import socket
import threading
import time

import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from animesh.app.audience import server as srv
from animesh.app.audience.protocol import CAPTION_MAGIC, CHARACTER_MAGIC, FRAME_MAGIC, parse_listen, read_frame
from animesh.app.audience.publish import Audience
from animesh.app.kiosk.config import config_from_dict
from animesh.app.session.core import Session
from animesh.benchmarks.audience_rig import LEFT, T0, ws_url
from animesh.engine.errors import UserError
from animesh.scenes.gltf_file import GltfFile
from animesh.systems.editing.log import EditLog
from animesh.systems.layout import skinned_mesh

pytestmark = pytest.mark.network
WAIT = 60.0  # generous: the machine may be loaded


def wait_for(cond, what: str, timeout: float = WAIT):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(0.01)
    pytest.fail(f"timed out waiting for {what}")


def recv_until(ws, magic: bytes, timeout: float = WAIT) -> bytes:
    end = time.monotonic() + timeout
    while True:
        msg = ws.recv(timeout=max(end - time.monotonic(), 0.01))
        if msg[:4] == magic:
            return msg


def pump(s, aud, ws, magic: bytes, draw: bool = False, timeout: float = WAIT, **publish) -> bytes:
    """Tick and publish until a message starting with ``magic`` arrives; returns it."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        s.step(draw=draw)
        aud.publish(s, **publish)
        try:
            msg = ws.recv(timeout=0.01)
        except TimeoutError:
            continue
        if msg[:4] == magic:
            return msg
    pytest.fail(f"no {magic!r} message")


def drain_newest_frame(ws, frame=None):
    """Read until a second passes without a message; the last frame read (newest)."""
    while True:
        try:
            msg = ws.recv(timeout=1.0)
        except TimeoutError:
            return frame
        if msg[:4] == FRAME_MAGIC:
            frame = read_frame(msg)


@pytest.fixture()
def live(small_squid):
    s = Session()
    s.open_log(EditLog(small_squid))
    assert s.execute("source", {"stream": "walk", "loop": True})["ok"]
    assert s.execute("bind", {"pairs": [f"{LEFT}={','.join(T0)}"]})["ok"]
    aud = Audience("127.0.0.1:0")
    yield s, aud
    aud.close()
    s.close()


def test_listen_addresses():
    assert parse_listen("8080") == ("127.0.0.1", 8080)
    assert parse_listen("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_listen("[::1]:80") == ("::1", 80)
    for bad in ("", "host:", "70000", "a b:1", "12:34:56"):
        with pytest.raises(UserError):
            parse_listen(bad)


def test_cli_refuses_a_bad_audience_address_and_one_without_realtime(run_cli, tmp_path):
    script = tmp_path / "s.json"
    script.write_text(json.dumps([{"t": 0, "do": "load", "target": "squid"}]))
    rc, out, err = run_cli("session", "--script", str(script), "--out", str(tmp_path / "o"), "--audience", "nope:x")
    assert rc == 2 and "--audience" in err and "Traceback" not in err
    rc, out, err = run_cli("session", "--script", str(script), "--out", str(tmp_path / "o"), "--audience", "0")
    assert rc == 2 and "needs --realtime" in err and len(err.strip().splitlines()) == 1


def test_kiosk_config_names_the_audience_address():
    assert config_from_dict({}).audience.listen is None
    cfg = config_from_dict({"audience": {"listen": "127.0.0.1:8380"}})
    assert cfg.audience.listen == ("127.0.0.1", 8380)


def test_the_frame_matrices_pose_the_glb_as_the_engine_poses_its_skin(live, tmp_path):
    s, aud = live
    with connect(ws_url(aud.url), max_size=None) as ws:
        glb = pump(s, aud, ws, CHARACTER_MAGIC, draw=True)
        frame = read_frame(pump(s, aud, ws, FRAME_MAGIC, draw=True))
        frame = drain_newest_frame(ws, frame)  # the frame published last arrives last
    assert frame["tick"] == s.next_tick and frame["generation"] == 1
    (tmp_path / "c.glb").write_bytes(glb[8:])
    g = GltfFile(tmp_path / "c.glb")
    attrs = g.doc["meshes"][0]["primitives"][0]["attributes"]
    rest = g.accessor(attrs["POSITION"]).astype(np.float64)
    joints = g.accessor(attrs["JOINTS_0"]).astype(np.int64)
    weights = g.accessor(attrs["WEIGHTS_0"]).astype(np.float64)
    m = frame["matrices"].astype(np.float64)
    homo = np.concatenate([rest, np.ones((len(rest), 1))], axis=1)
    posed = np.einsum("vk,vkij,vj->vi", weights, m[joints], homo)
    engine, _ = skinned_mesh(s.world, s.ce)
    assert np.abs(posed - engine).max() < 1e-4 * max(np.abs(engine).max(), 1.0)
    # and the pose is not the rest pose (the walk drives a tentacle)
    assert np.abs(posed - rest).max() > 1e-3


def test_after_an_edit_a_page_gets_the_new_character_then_frames_of_it(live):
    s, aud = live
    with connect(ws_url(aud.url), max_size=None) as ws:
        first = pump(s, aud, ws, CHARACTER_MAGIC)
        j0 = s.character.skeleton.joint_count
        entry = s.execute("edit", {"op": "cut", "bone": "tentacle0_6", "at": 0.5, "time": 0.0})
        assert entry["ok"], entry
        second = pump(s, aud, ws, CHARACTER_MAGIC)
        assert int.from_bytes(second[4:8], "little") == 2 and second != first
        fr = read_frame(pump(s, aud, ws, FRAME_MAGIC))
        assert fr["generation"] == 2
        assert len(fr["matrices"]) == s.character.skeleton.joint_count != j0


def test_caption_names_the_take_and_the_performers_colour(live):
    s, aud = live
    with connect(ws_url(aud.url), max_size=None) as ws:
        s.execute("record_start")
        for _ in range(20):
            s.step()
        s.execute("record_stop")
        msg = pump(s, aud, ws, CAPTION_MAGIC, performer=("p1", (255, 128, 0)))
    cap = json.loads(msg[8:8 + int.from_bytes(msg[4:8], "little")])
    assert cap == {"character": s.character.name, "take": s.character.takes[-1].name, "performer": "p1",
                   "colour": "#ff8000"}


def test_frame_bytes_per_viewer_reach_the_sessions_telemetry(live):
    s, aud = live
    with connect(ws_url(aud.url), max_size=None) as ws:
        def read():
            try:
                while True:
                    ws.recv()
            except ConnectionClosed:
                pass
        recv = threading.Thread(target=read, daemon=True)
        recv.start()
        tel = s.world.resource("telemetry")
        end = time.monotonic() + WAIT

        def published():
            s.step()
            aud.publish(s)
            time.sleep(0.005)
            return tel.counters.get("audience_frame_bytes_per_client_per_s", 0) > 0 or time.monotonic() > end
        wait_for(published, "the audience figures in the telemetry")
        assert tel.counters["audience_clients"] == 1
        j = s.character.skeleton.joint_count
        assert aud.stats()["frame_bytes_total"] % (80 + 48 * j) == 0  # whole frames only


@pytest.fixture()
def server():
    sv = srv.AudienceServer("127.0.0.1", 0, max_fps=0)
    sv.start()
    sv.set_character(1, b"not a real glb")
    yield sv
    sv.stop()


def test_a_slow_viewer_skips_frames_and_never_queues_them(server):
    slow = socket.create_connection(("127.0.0.1", server.port))
    slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    slow.sendall(b"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                 b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
    assert b"101" in slow.recv(12)  # then it reads nothing more
    got: list[int] = []
    stop = threading.Event()

    def fast_viewer():
        with connect(ws_url(server.url), max_size=None) as ws:
            while not stop.is_set():
                try:
                    msg = ws.recv(timeout=0.5)
                except TimeoutError:
                    continue
                if msg[:4] == FRAME_MAGIC:
                    got.append(int.from_bytes(msg[4:8], "little"))

    viewer = threading.Thread(target=fast_viewer, daemon=True)
    viewer.start()
    wait_for(lambda: server.stats()["clients"] == 2, "both viewers")
    frame = FRAME_MAGIC + (1).to_bytes(4, "little") + bytes(64 * 1024)
    published = 0

    def skipped():
        nonlocal published
        for _ in range(20):
            server.publish_frame(1, frame)
            published += 1
        time.sleep(0.002)
        return server.stats()["frames_skipped"] > 0
    wait_for(skipped, "the slow viewer to skip frames")
    # What waits for the slow viewer is bounded: its socket buffer, never a queue of frames.
    waiting = [c.ws.transport.get_write_buffer_size() for c in list(server._clients)]
    assert max(waiting) <= srv.SLOW_CLIENT_BYTES + len(frame) + 1024
    wait_for(lambda: len(got) > 5, "frames at the fast viewer")
    stop.set()
    viewer.join(timeout=WAIT)
    slow.close()
    assert len(got) < published  # newest only: frames published meanwhile were skipped


def _http(port: int, path: str, method: str = "GET"):
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=WAIT)
    c.request(method, path)
    r = c.getresponse()
    body = r.read()
    c.close()
    return r.status, r.getheader("Content-Type"), body


@pytest.mark.skipif(bool(srv.vendor_missing()), reason="three.js is not vendored (run ./setup.sh with npm)")
def test_the_page_and_its_modules_are_served_with_their_types_and_nothing_else(server):
    st, kind, body = _http(server.port, "/")
    assert st == 200 and kind.startswith("text/html") and b"audience.js" in body
    st, kind, body = _http(server.port, "/audience.js")
    assert st == 200 and kind.startswith("text/javascript")
    st, kind, body = _http(server.port, "/vendor/build/three.module.min.js")
    assert st == 200 and kind.startswith("text/javascript") and len(body) > 100_000
    for path in ("/../server.py", "/%2e%2e/server.py", "/nothing.html", "/vendor/../../publish.py"):
        assert _http(server.port, path)[0] == 404, path


def test_without_the_vendored_three_js_the_page_says_so_in_one_line(server, monkeypatch, tmp_path, caplog):
    bare = tmp_path / "static"
    bare.mkdir()
    shutil.copy(srv.STATIC / "index.html", bare / "index.html")
    monkeypatch.setattr(srv, "STATIC", bare)
    st, _, body = _http(server.port, "/")
    assert st == 503 and body.decode().strip() == srv.MISSING_VENDOR
    with caplog.at_level(logging.WARNING, logger="animesh.audience"):
        other = srv.AudienceServer("127.0.0.1", 0)
        other.start()
        other.stop()
    assert srv.MISSING_VENDOR in caplog.text


def test_garbage_huge_talkative_and_stalled_clients_cost_nothing_and_are_logged(server, monkeypatch, caplog):
    caplog.set_level(logging.INFO, logger="animesh.audience")
    stop = threading.Event()
    got: list[int] = []

    def viewer():
        with connect(ws_url(server.url), max_size=None) as ws:
            while not stop.is_set():
                try:
                    if ws.recv(timeout=0.5)[:4] == FRAME_MAGIC:
                        got.append(1)
                except TimeoutError:
                    pass

    def feed():
        while not stop.is_set():
            server.publish_frame(1, FRAME_MAGIC + bytes(200))
            time.sleep(0.01)

    threads = [threading.Thread(target=viewer, daemon=True), threading.Thread(target=feed, daemon=True)]
    for t in threads:
        t.start()
    wait_for(lambda: got, "the good viewer's first frame")
    # garbage instead of HTTP
    g = socket.create_connection(("127.0.0.1", server.port))
    g.sendall(b"\x00\xff\x13\x37 not http at all\r\n\r\n")
    g.settimeout(WAIT)
    assert g.recv(4096) is not None
    # a slowloris: half a request, then nothing (the server drops it after OPEN_TIMEOUT)
    slow = socket.create_connection(("127.0.0.1", server.port))
    slow.sendall(b"GET /ws HTTP/1.1\r\nHost: x\r\n")
    slow.settimeout(srv.OPEN_TIMEOUT + WAIT)
    # a client that talks to a read-only view, one that sends a huge message
    closes = {}
    for name, payload in (("talk", "hello"), ("huge", b"x" * (srv.MAX_MESSAGE * 64))):
        with connect(ws_url(server.url), max_size=None) as ws:
            ws.send(payload)
            with pytest.raises(ConnectionClosed) as e:
                while True:
                    ws.recv(timeout=WAIT)
            closes[name] = (e.value.rcvd.code if e.value.rcvd else None)
    assert closes == {"talk": 1008, "huge": 1009}
    while True:  # the server hangs up on the stalled request
        chunk = slow.recv(4096)
        if not chunk:
            break
    n = len(got)
    wait_for(lambda: len(got) > n + 5, "frames at the good viewer after the bad ones")
    stop.set()
    for t in threads:
        t.join(timeout=WAIT)
    g.close()
    slow.close()
    st = server.stats()
    assert st["bad_requests"] >= 2 and st["closed_sent_data"] == 1 and st["closed_too_big"] == 1
    lines = [r.getMessage() for r in caplog.records if r.name == "animesh.audience" and r.levelno >= logging.WARNING]
    assert any("sent data to a read-only view" in m for m in lines)
    assert any(f"over {srv.MAX_MESSAGE} bytes" in m for m in lines)
    assert sum("request failed" in m for m in lines) >= 2
    assert "Traceback" not in caplog.text and all("\n" not in m for m in lines)


def test_a_new_server_takes_the_same_port_and_a_viewer_reconnects(live):
    s, aud = live
    port = aud.port
    with connect(ws_url(aud.url), max_size=None) as ws:
        pump(s, aud, ws, CHARACTER_MAGIC)
        aud.close()
        with pytest.raises(ConnectionClosed):
            while True:
                ws.recv(timeout=WAIT)
    again = Audience(("127.0.0.1", port))
    try:
        with connect(ws_url(again.url), max_size=None) as ws:
            assert pump(s, again, ws, CHARACTER_MAGIC)[:4] == CHARACTER_MAGIC
            assert read_frame(pump(s, again, ws, FRAME_MAGIC))["generation"] == 1
    finally:
        again.close()


def test_a_kiosk_with_an_audience_address_streams_its_first_creature(tmp_path):
    from support.kiosk_runs import kiosk_config

    from animesh.app.kiosk.kiosk import Kiosk
    from animesh.app.kiosk.visitors import VisitPlan

    with socket.socket() as probe:  # a free port: the config wants a real one
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    cfg = kiosk_config(tmp_path, audience={"listen": f"127.0.0.1:{port}"})
    k = Kiosk(cfg, plan=VisitPlan([], [], 60.0), window=False, draw=False, status=False, watchdog=False, stderr=False)
    try:
        got: dict = {}
        with connect(ws_url(k.audience.url), max_size=None) as ws:
            end = time.monotonic() + WAIT
            while not (CHARACTER_MAGIC in got and FRAME_MAGIC in got) and time.monotonic() < end:
                k.run_simulated(0.1)
                try:
                    while True:
                        msg = ws.recv(timeout=0.05)
                        got.setdefault(msg[:4], msg)
                except TimeoutError:
                    pass
        ch = k.stages[0].session.character
        assert len(read_frame(got[FRAME_MAGIC])["matrices"]) == ch.skeleton.joint_count
        cap = got[CAPTION_MAGIC]
        assert json.loads(cap[8:8 + int.from_bytes(cap[4:8], "little")])["character"] == ch.name
    finally:
        k.close("test over", 0)


@pytest.mark.parametrize("scene_cam", [True, False])
def test_a_sessions_audience_camera_walks_with_the_character(small_squid, scene_cam):
    # The walk with root motion carries the squid away; the session's audience camera (the
    # scene's, or a framing where the scene names none) keeps it in view: it moves with the
    # squid's root, and a frame message carries it.
    from animesh.app.audience.protocol import frame_message
    from animesh.app.audience.publish import FollowCamera, scene_camera

    if not scene_cam:
        small_squid.meta = {k: v for k, v in small_squid.meta.items() if k not in ("camera", "show_camera")}
    s = Session()
    s.open_log(EditLog(small_squid))
    try:
        named = scene_camera(s.character)
        assert (named is not None) == scene_cam
        assert s.execute("source", {"stream": "walk", "root_motion": "scale"})["ok"]
        assert s.execute("bind", {"pairs": [f"{LEFT}={','.join(T0)}"]})["ok"]
        follow = FollowCamera()
        root = int(s.character.skeleton.roots()[0])
        rows = s.world.table("joints").rows(s.ce)
        seen = []
        for _ in range(480):
            s.step(draw=True)
            eye, target, up, fov = follow(s)
            at = s.world.table("joints").columns["display_pos"][rows][root]
            seen.append((np.array(eye), np.array(target), at.copy()))
        eyes, targets, roots = (np.array(x) for x in zip(*seen))
        if named is not None:  # the scene's own camera where the squid first stood
            assert np.allclose(eyes[0], named[0]) and np.allclose(targets[0], named[1])
        assert np.linalg.norm((roots[-1] - roots[0])[[0, 2]]) > 0.3  # the squid walked
        assert np.allclose(targets - roots, targets[0] - roots[0])    # the camera with it
        assert np.allclose(eyes - targets, eyes[0] - targets[0])
        assert eyes[0][2] - targets[0][2] > 0 and fov == 35.0           # from the front
        frame = read_frame(frame_message(1, s.next_tick, s.time, np.zeros((2, 3, 4), np.float32),
                                         (eye, target, up, fov)))
        assert frame["flags"] & 1 and np.allclose(frame["camera"][3:6], target, atol=1e-4)
    finally:
        s.close()
