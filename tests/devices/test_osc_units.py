"""The Kinect OSC route as real bridges send it, through the real route on loopback: OSCeleton's
``/joint sifff`` in metres, millimetres and normalised 0-1 (one bundle per user per frame, the
"immediately" time tag), Zillode's OSCeleton-KinectSDK ``/joint siiffffd`` in centimetres,
units given or worked out; a stream that fits no unit says why; recycled user ids; garbage and
partial frames that never narrow later frames."""
import socket
import subprocess
import time

import numpy as np
import pytest
from pythonosc import osc_bundle_builder, osc_message_builder, udp_client

from animesh.app.kiosk.people import BodyRoute
from animesh.devices import oscwire
from animesh.devices.routes import make_route
from animesh.devices.source import LOST
from animesh.engine.errors import UserError
from support.devtools import collect, wait_until
from support.osc_peer import OPENNI

V1_OF = {"head": "Head", "neck": "ShoulderCenter", "torso": "Spine", "r_shoulder": "ShoulderRight",
         "r_elbow": "ElbowRight", "r_hand": "HandRight", "l_shoulder": "ShoulderLeft", "l_elbow": "ElbowLeft",
         "l_hand": "HandLeft", "r_hip": "HipRight", "r_knee": "KneeRight", "r_foot": "FootRight",
         "l_hip": "HipLeft", "l_knee": "KneeLeft", "l_foot": "FootLeft"}
# A standing adult 2.4 m in front of a sensor mounted 1 m above the floor (metres, +Y up).
STANDING = {"head": (0.05, 0.62, 2.4), "neck": (0.05, 0.42, 2.4), "torso": (0.05, 0.15, 2.4),
            "r_shoulder": (-0.15, 0.40, 2.4), "r_elbow": (-0.38, 0.25, 2.45), "r_hand": (-0.5, 0.05, 2.4),
            "l_shoulder": (0.25, 0.40, 2.4), "l_elbow": (0.45, 0.22, 2.4), "l_hand": (0.55, 0.0, 2.35),
            "r_hip": (-0.05, -0.05, 2.4), "r_knee": (-0.07, -0.5, 2.42), "r_foot": (-0.08, -0.95, 2.45),
            "l_hip": (0.15, -0.05, 2.4), "l_knee": (0.17, -0.5, 2.42), "l_foot": (0.18, -0.95, 2.45)}


def pose(frame):
    """The standing body with its left hand moving a little each frame (metres)."""
    out = dict(STANDING)
    x, y, z = out["l_hand"]
    out["l_hand"] = (x, y + 0.01 * frame, z)
    return out


def in_units(unit, xyz):
    x, y, z = xyz
    if unit == "m":
        return x, y, z
    if unit == "cm":
        return 100 * x, 100 * y, 100 * z
    if unit == "mm":
        return 1000 * x, 1000 * y, 1000 * z
    # OSCeleton's normalisation of real-world millimetres
    return (1280 - 1000 * x) / 2560, (960 - 1000 * y) / 1920, 1000 * z * 7.8125 / 10000


def osceleton_bundle(user, frame, unit):
    """One frame of one user as OSCeleton sends it: one bundle, "immediately" time tag."""
    bb = osc_bundle_builder.OscBundleBuilder(osc_bundle_builder.IMMEDIATELY)
    for name, xyz in pose(frame).items():
        mb = osc_message_builder.OscMessageBuilder(address="/joint")
        mb.add_arg(name)
        mb.add_arg(user)
        for v in in_units(unit, xyz):
            mb.add_arg(float(v), "f")
        bb.add_content(mb.build())
    return bb.build().dgram


def zillode_messages(user, frame, ms):
    """One frame as Zillode's OSCeleton-KinectSDK sends it: a message per joint, /joint
    siiffffd (name, sensor, user, x, y downwards, z in centimetres, confidence, ms)."""
    out = []
    for name, (x, y, z) in pose(frame).items():
        mb = osc_message_builder.OscMessageBuilder(address="/joint")
        for v, t in ((name, "s"), (0, "i"), (user, "i"), (100 * x, "f"), (-100 * y, "f"), (100 * z, "f"),
                     (1.0, "f"), (float(ms), "d")):
            mb.add_arg(v, t)
        out.append(mb.build().dgram)
    return out


def assert_pose(frame, k, sk, atol):
    for name, xyz in pose(k).items():
        np.testing.assert_allclose(frame.positions[sk.index(V1_OF[name])], xyz, atol=atol)


def opened(spec):
    src = make_route(spec, port=0)
    src.open()
    return src


@pytest.mark.parametrize("unit", ["m", "mm", "normalised"])
@pytest.mark.parametrize("given", [False, True])
def test_osceleton_bundles_in_each_unit(unit, given):
    b = opened(f"osceleton?units={unit}" if given else "osceleton")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for k in range(6):
            sock.sendto(osceleton_bundle(1, k, unit), ("127.0.0.1", b.port))
        frames = collect(b, 6)
        assert len(frames) == 6 and b.unit == unit and b.units_problem == ""
        assert b.units_status["how"] == ("given" if given else b.units_status["how"]) and b.units_status["how"]
        sk = b.topology.skeleton
        assert b.topology.units == 1.0  # frames carry metres whatever the bridge sent
        for k, f in enumerate(frames):
            assert_pose(f, k, sk, atol=2e-4 if unit == "m" else 2e-3)
            assert np.all(np.isfinite(f.positions[f.confidence > 0]))
        assert b.status.faults == 0
        # the "immediately" time tag is no time: device times are arrivals, never 1900
        assert all(f.t_device > 0 and abs(f.t_device - time.monotonic()) < 60 for f in frames)
    finally:
        sock.close()
        b.close()


@pytest.mark.parametrize("spec", ["osceleton", "osceleton?units=cm"])
def test_zillode_kinectsdk_in_centimetres(spec):
    b = opened(spec)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for k in range(5):
            for d in zillode_messages(7, k, 1_700_000_000_000 + 33 * k):
                sock.sendto(d, ("127.0.0.1", b.port))
        frames = collect(b, 4)  # the last frame ends when its time is over (50 ms, or the next frame)
        assert len(frames) >= 4 and b.dialect == "kinectsdk" and b.unit == "cm"
        sk = b.topology.skeleton
        for k, f in enumerate(frames):
            assert_pose(f, k, sk, atol=1e-4)  # y back upwards, centimetres to metres
            assert f.t_device == pytest.approx(1_700_000_000 + 0.033 * k, abs=1e-6)  # its own clock, ms
        assert b.status.faults == 0
    finally:
        sock.close()
        b.close()


def test_millimetres_from_liblo_oscsend():
    b = opened("osceleton")
    try:
        for k in range(2):
            for name, xyz in pose(k).items():
                x, y, z = in_units("mm", xyz)
                subprocess.run(["oscsend", "localhost", str(b.port), "/joint", "sifff", name, "1",
                                repr(x), repr(y), repr(z)], check=True, timeout=10)
        frames = collect(b, 2, timeout=5.0)
        assert len(frames) == 2 and b.unit == "mm"
        assert_pose(frames[1], 1, b.topology.skeleton, atol=1e-3)
    finally:
        b.close()


def test_values_that_fit_no_unit_say_why_once_not_per_frame():
    b = opened("osceleton")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        bundle = oscwire.encode_bundle([oscwire.encode_message("/joint", name, 1, *(1e5 * np.array(xyz)))
                                        for name, xyz in STANDING.items()])
        for _ in range(40):
            sock.sendto(bundle, ("127.0.0.1", b.port))
        assert wait_until(lambda: b.units_waiting >= 40, 5.0, poll=b)
        assert b.unit is None and "fit no unit" in b.units_problem and "units=" in b.units_problem
        assert b.status.faults == 1 and b.status.last_fault == b.units_problem
        assert b.units_status == {"units": "unknown", "how": "not worked out yet", "problem": b.units_problem}
    finally:
        sock.close()
        b.close()


def test_kiosk_status_says_units_and_why_none_fit(caplog):
    route = BodyRoute(0, "osceleton", port=0, now_fn=time.monotonic, device_clock=time.monotonic)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        port = route.source.port
        for k in range(3):
            sock.sendto(osceleton_bundle(1, k, "mm"), ("127.0.0.1", port))
        assert wait_until(lambda: route.update(time.monotonic(), set()) or route.state()["units"] == "mm", 5.0)
        assert "worked out" in route.state()["units_how"] and route.state()["units_problem"] == ""
    finally:
        route.close()
    route = BodyRoute(0, "osceleton", port=0, now_fn=time.monotonic, device_clock=time.monotonic)
    try:
        bundle = oscwire.encode_bundle([oscwire.encode_message("/joint", name, 1, *(1e5 * np.array(xyz)))
                                        for name, xyz in STANDING.items()])
        sock.sendto(bundle, ("127.0.0.1", route.source.port))
        with caplog.at_level("WARNING", logger="animesh.kiosk"):
            assert wait_until(lambda: route.update(time.monotonic(), set()) or route.state()["units_problem"], 5.0)
            route.update(time.monotonic(), set())
        assert "fit no unit" in route.state()["units_problem"] and route.state()["units"] == "unknown"
        assert sum("fit no unit" in r.getMessage() for r in caplog.records) == 1  # logged once
    finally:
        sock.close()
        route.close()


def test_route_units_option_is_checked():
    with pytest.raises(UserError, match="units"):
        make_route("osceleton?units=furlongs")
    with pytest.raises(UserError, match="takes no options"):
        make_route("vmc?units=mm")


def test_a_recycled_user_id_after_calibration_is_a_new_person_and_no_nap():
    """OpenNI frees id 1 at /lost_user and hands it to the next child at /new_user; their joints
    come after calibration (3 s here, past the 3 s nap delay): the kiosk must not call the
    bridge stopped, and the newcomer is a new person."""
    route = BodyRoute(0, "osceleton", port=0, nap_after=3.0, now_fn=time.monotonic, device_clock=time.monotonic)
    c = udp_client.SimpleUDPClient("127.0.0.1", route.source.port)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    bridge = route.source
    try:
        c.send_message("/new_user", 1)
        c.send_message("/new_skel", 1)
        for k in range(10):  # the first child stands mid-view
            sock.sendto(osceleton_bundle(1, k, "m"), ("127.0.0.1", route.source.port))
        assert wait_until(lambda: route.update(time.monotonic(), set()) or
                          (route.persons.get("0:1") is not None and route.persons["0:1"].middle), 5.0)
        first = route.persons["0:1"]
        c.send_message("/lost_user", 1)
        c.send_message("/new_user", 1)  # the id comes back at once, for someone new
        assert wait_until(lambda: bridge.recycled == 1, 5.0)
        calibrating_until = time.monotonic() + 3.5  # the newcomer holds the calibration pose
        while time.monotonic() < calibrating_until:
            route.update(time.monotonic(), set())
            assert not route.down, route.reason
            time.sleep(0.05)
        for k in range(5):
            sock.sendto(osceleton_bundle(1, k, "m"), ("127.0.0.1", route.source.port))
        assert wait_until(lambda: route.update(time.monotonic(), set()) or
                          (route.persons["0:1"] is not first and route.persons["0:1"].frames >= 5), 5.0)
        assert not route.down and first.inner.status.state == LOST
        assert route.persons["0:1"].inner is bridge.people[1]
    finally:
        sock.close()
        route.close()


def test_garbage_then_partial_frames_then_every_valid_frame_whole():
    b = opened("osceleton")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = ("127.0.0.1", b.port)
    rng = np.random.default_rng(7)
    sk = b.topology.skeleton
    try:
        sock.sendto(osceleton_bundle(1, 0, "m"), addr)
        assert len(collect(b, 1)) == 1 and b.unit == "m"
        for i in range(300):  # a flood of garbage: random bytes, broken OSC, absurd joints
            kind = i % 4
            if kind == 0:
                d = rng.bytes(int(rng.integers(1, 120)))
            elif kind == 1:
                d = b"/joint\x00\x00,sifff\x00\x00head"
            elif kind == 2:
                d = oscwire.encode_message("/joint", str(rng.choice(OPENNI)), 1, *rng.normal(0, 1e30, 3).tolist())
            else:
                d = oscwire.encode_bundle([oscwire.encode_message("/joint", "r_knee", 1, float("nan"), 0.0, 1.0)],
                                          timetag=int(rng.integers(2, 2 ** 40)))
            sock.sendto(d, addr)
        for k in range(20):  # valid, but only the head
            sock.sendto(oscwire.encode_bundle([oscwire.encode_message("/joint", "head", 1, *STANDING["head"])]), addr)
        head = sk.index("Head")
        drained = []

        def heads_seen():  # the garbage and the head-only frames have all been taken in
            drained.extend(b.poll(time.monotonic()))
            return sum(1 for f in drained if f.confidence[head] > 0 and (f.confidence > 0).sum() == 1) >= 20
        assert wait_until(heads_seen, 10.0)
        faults = b.status.faults
        n = 40
        for k in range(n):  # valid full bundles, "immediately" time tag
            sock.sendto(osceleton_bundle(1, k, "m"), addr)
        frames = collect(b, n, timeout=10.0)
        assert len(frames) == n
        for k, f in enumerate(frames):  # every later frame has every joint
            assert {sk.names[j] for j in np.flatnonzero(f.confidence > 0)} >= set(V1_OF.values())
            assert_pose(f, k, sk, atol=2e-4)
        assert b.status.faults == faults  # no out-of-order (or any) fault for valid bundles
        assert all(f.t_device > 0 for f in frames)
    finally:
        sock.close()
        b.close()


def test_real_time_tags_are_device_time_and_a_restart_is_kept():
    b = opened("osceleton")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        def bundle(t, k):
            parts = [oscwire.encode_message("/joint", name, 1, *xyz) for name, xyz in pose(k).items()]
            ntp = int((t + 2208988800) * 2 ** 32)
            return oscwire.encode_bundle(parts, timetag=ntp)
        times = [1_700_000_000.0 + k / 30 for k in range(5)] + [1_600_000_000.0 + k / 30 for k in range(5)]
        for k, t in enumerate(times):
            sock.sendto(bundle(t, k), ("127.0.0.1", b.port))
        frames = collect(b, len(times))
        assert [f.t_device for f in frames] == pytest.approx(times, abs=1e-6)
        assert b.status.faults == 0
    finally:
        sock.close()
        b.close()


def test_record_writes_the_units_and_inspect_says_them(tmp_path):
    import json
    import os
    import sys

    from animesh.app.cmd_record import Recorder
    from animesh.devices.recording import RecordingWriter, read_recording
    b = opened("osceleton")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    out = tmp_path / "mm.mcap"
    writer = RecordingWriter(str(out))
    rec = Recorder(b, writer, out=None)
    try:
        for k in range(8):
            sock.sendto(osceleton_bundle(1, k, "mm"), ("127.0.0.1", b.port))
        assert wait_until(lambda: rec.step(time.monotonic()) is None or rec.frames >= 16, 5.0)
        assert "units mm" in rec.line()
    finally:
        sock.close()
        b.close()
        writer.close()
    recording = read_recording(str(out))
    units = [e for e in recording.events if e.get("event") == "units"]
    assert units and units[0]["stream"] == "osceleton" and units[0]["units"] == "mm"
    _, frames = recording.streams["osceleton"]
    assert_pose(frames[2], 2, recording.streams["osceleton"][0].skeleton, atol=1e-3)  # stored in metres
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    r = subprocess.run([sys.executable, "-c", "import sys; from animesh.app.cli import main; sys.exit(main())",
                        "inspect", str(out), "--json"], cwd=root, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)["routes"]["osceleton"]
    assert info["units"]["units"] == "mm" and info["restarts"] == 0


def test_kiosk_config_units_become_the_routes_option():
    from animesh.app.kiosk.config import config_from_dict
    cfg = config_from_dict({"device": [{"route": "osceleton", "units": "mm"}, {"route": "nimate"}]})
    assert cfg.devices[0].route == "osceleton?units=mm" and cfg.devices[1].route == "nimate"
    assert make_route(cfg.devices[0].route, port=0).unit == "mm"
    assert make_route(cfg.devices[1].route, port=0).units_mode == "auto"
    with pytest.raises(UserError, match=r"\[\[device\]\] 1 units: .*takes no units"):
        config_from_dict({"device": [{"route": "leap", "units": "mm"}]})
    with pytest.raises(UserError, match="units must be one of"):
        config_from_dict({"device": [{"route": "osceleton", "units": "inches"}]})


@pytest.mark.parametrize("spec", ["osceleton?units=m", "osceleton"])
def test_head_only_messages_first_never_narrow_the_full_bundles_after(spec):
    """20 valid head-only messages before any full frame (a child half in view), then full
    bundles: every full bundle is one whole frame, with no fault."""
    b = opened(spec)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = ("127.0.0.1", b.port)
    sk = b.topology.skeleton
    try:
        for _ in range(20):
            sock.sendto(oscwire.encode_message("/joint", "head", 1, *STANDING["head"]), addr)
        drained = []

        def taken_in():  # every head-only message made its frame (or waited for the units)
            drained.extend(b.poll(time.monotonic() + 1.0))  # +1 s: the last one's time is over
            return len(drained) >= 20 or b.units_waiting >= 20
        assert wait_until(taken_in, 10.0)
        faults = b.status.faults
        n = 30
        for k in range(n):
            sock.sendto(osceleton_bundle(1, k, "m"), addr)
        frames = collect(b, n, timeout=10.0)
        assert len(frames) == n, drained
        for k, f in enumerate(frames):
            assert {sk.names[j] for j in np.flatnonzero(f.confidence > 0)} >= set(V1_OF.values())
            assert_pose(f, k, sk, atol=2e-4)
        assert b.status.faults == faults
    finally:
        sock.close()
        b.close()


def test_a_bridge_killed_in_the_middle_of_a_frame_under_a_child_mid_view_is_taking_a_nap():
    """OSCeleton sends a frame as one message per joint; killed between two of them, it leaves
    a partial frame that the decoder flushes, without the hips. That frame says nothing about
    where the child stood: the silence after it, with the child last seen mid-view, is the
    bridge that stopped."""
    route = BodyRoute(0, "osceleton", port=0, nap_after=1.0, now_fn=time.monotonic, device_clock=time.monotonic)
    c = udp_client.SimpleUDPClient("127.0.0.1", route.source.port)
    try:
        c.send_message("/new_user", 1)
        for k in range(10):
            for name, xyz in pose(k).items():
                c.send_message("/joint", [name, 1, *map(float, xyz)])
            time.sleep(1 / 30)  # the bridge's own pace (30 frames a second)
        assert wait_until(lambda: route.update(time.monotonic(), set()) or
                          (route.persons.get("0:1") is not None and route.persons["0:1"].middle), 5.0)
        for name, xyz in list(pose(10).items())[:2]:  # head and neck, then the bridge is gone
            c.send_message("/joint", [name, 1, *map(float, xyz)])
        assert wait_until(lambda: route.update(time.monotonic(), set()) or route.down, 10.0), \
            (route.persons["0:1"].middle, route.state())
        assert "went silent" in route.reason and "mid-view" in route.reason
    finally:
        route.close()
