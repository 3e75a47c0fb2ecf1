"""OSCeleton, KinectV2-OSC and NI mate on loopback, from real OSC peers."""
import math
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from pythonosc import osc_bundle_builder, osc_message_builder, udp_client

from animesh.devices import oscwire
from animesh.devices.osc_kinect import OscKinectBridge
from animesh.devices.source import LIVE, LOST, STALLED
from support.devtools import collect, wait_until
from support.osc_peer import OPENNI, f32, joint_value, send_osceleton_frame

V1_OF = {"head": "Head", "neck": "ShoulderCenter", "torso": "Spine", "r_shoulder": "ShoulderRight",
         "r_elbow": "ElbowRight", "r_hand": "HandRight", "l_shoulder": "ShoulderLeft", "l_elbow": "ElbowLeft",
         "l_hand": "HandLeft", "r_hip": "HipRight", "r_knee": "KneeRight", "r_foot": "FootRight",
         "l_hip": "HipLeft", "l_knee": "KneeLeft", "l_foot": "FootLeft"}






@pytest.fixture
def osceleton():
    b = OscKinectBridge("osceleton", port=0)
    b.open()
    yield b
    b.close()




def test_osceleton_python_osc_two_people(osceleton):
    c = udp_client.SimpleUDPClient("127.0.0.1", osceleton.port)
    for u in (1, 2):
        c.send_message("/new_user", u)
        c.send_message("/new_skel", u)
    for fr in range(4):
        send_osceleton_frame(c, 1, fr)
        send_osceleton_frame(c, 2, fr)
    frames = collect(osceleton, 4)
    assert len(frames) == 4
    assert osceleton.primary == 1 and set(osceleton.people) == {1, 2}
    sk = osceleton.topology.skeleton
    for fr, f in enumerate(frames):
        for k, name in enumerate(OPENNI):
            np.testing.assert_array_equal(f.positions[sk.index(V1_OF[name])], joint_value(1, k, fr))
    # HipCenter is not sent by OpenNI: the midpoint of the hips. Nor are the wrists: 3/4 of the
    # way from elbow to hand (Kinect v1's 0.25 m of 0.33 m), so the arm stays one chain.
    hc = frames[0].positions[sk.index("HipCenter")]
    np.testing.assert_allclose(hc, 0.5 * (np.array(joint_value(1, 9, 0)) + joint_value(1, 12, 0)))
    for side, elbow, hand in (("Left", 7, 8), ("Right", 4, 5)):
        e, h = np.array(joint_value(1, elbow, 2)), np.array(joint_value(1, hand, 2))
        np.testing.assert_allclose(frames[2].positions[sk.index("Wrist" + side)], e + 0.75 * (h - e), atol=1e-12)
        assert frames[2].confidence[sk.index("Wrist" + side)] == 1.0
    assert frames[0].confidence[sk.index("AnkleLeft")] == 0.0  # unknown, and said so
    p2 = collect(osceleton.people[2], 4)
    assert len(p2) == 4
    np.testing.assert_array_equal(p2[3].positions[sk.index("Head")], joint_value(2, 0, 3))
    # The second person's frames never leak into the primary stream.
    assert all(f.positions[sk.index("Head")][0] == joint_value(1, 0, 0)[0] for f in frames)
    c.send_message("/lost_user", 1)
    assert wait_until(lambda: osceleton.people[1].status.state == LOST, 1.0, poll=osceleton.people[1])
    assert "lost user 1" in osceleton.people[1].status.reason


def test_osceleton_from_liblo_oscsend(osceleton):
    for fr in range(2):
        for k, name in enumerate(OPENNI):
            x, y, z = joint_value(7, k, fr)
            subprocess.run(["oscsend", "localhost", str(osceleton.port), "/joint", "sifff", name, "7",
                            repr(x), repr(y), repr(z)], check=True, timeout=10)
    frames = collect(osceleton, 2, timeout=3.0)
    assert len(frames) == 2
    sk = osceleton.topology.skeleton
    for k, name in enumerate(OPENNI):
        np.testing.assert_allclose(frames[1].positions[sk.index(V1_OF[name])], joint_value(7, k, 1), rtol=1e-6)
    assert osceleton.status.faults == 0 and osceleton.status.state == LIVE


def test_osceleton_nan_and_garbage_are_faults_not_crashes(osceleton):
    c = udp_client.SimpleUDPClient("127.0.0.1", osceleton.port)
    send_osceleton_frame(c, 1, 0)
    collect(osceleton, 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.sendto(b"\x00\x01garbage", ("127.0.0.1", osceleton.port))
    sock.sendto(b"/joint\x00\x00,sifff\x00\x00head", ("127.0.0.1", osceleton.port))  # truncated
    for k, name in enumerate(OPENNI):
        c.send_message("/joint", [name, 1, math.nan if name == "head" else 0.5, 0.5, 0.5])
    frames = collect(osceleton, 1)
    assert len(frames) == 1
    sk = osceleton.topology.skeleton
    assert frames[0].confidence[sk.index("Head")] == 0.0
    seen = frames[0].confidence > 0
    assert np.all(np.isfinite(frames[0].positions[seen]))
    assert np.all(np.isnan(frames[0].positions[~seen]))  # an absent joint is absent, not NaN garbage
    assert frames[0].confidence[sk.index("HandLeft")] == 1.0
    assert osceleton.status.faults >= 3


def test_peer_killed_mid_stream_stalls_then_recovers(osceleton):
    code = ("import sys,time\nfrom pythonosc import udp_client\n"
            f"c=udp_client.SimpleUDPClient('127.0.0.1',{osceleton.port})\nnames={OPENNI!r}\n"
            "i=0\nwhile True:\n  [c.send_message('/joint',[n,1,0.1,0.2,float(i)]) for n in names]\n"
            "  i+=1; time.sleep(1/60)\n")
    peer = subprocess.Popen([sys.executable, "-c", code])
    try:
        frames = collect(osceleton, 10, timeout=10.0)
        assert len(frames) >= 10 and osceleton.status.state == LIVE
    finally:
        peer.kill()
        peer.wait()
    assert wait_until(lambda: osceleton.status.state == STALLED, 2.0, poll=osceleton)
    c = udp_client.SimpleUDPClient("127.0.0.1", osceleton.port)
    send_osceleton_frame(c, 1, 9)
    send_osceleton_frame(c, 1, 10)
    assert wait_until(lambda: osceleton.status.state == LIVE, 2.0, poll=osceleton)


V2_NAMES = ["SpineBase", "SpineMid", "Neck", "Head", "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
            "ShoulderRight", "ElbowRight", "WristRight", "HandRight", "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
            "HipRight", "KneeRight", "AnkleRight", "FootRight", "SpineShoulder", "HandTipLeft", "ThumbLeft",
            "HandTipRight", "ThumbRight"]


def test_kinectv2_osc_bodies():
    b = OscKinectBridge("kinectv2-osc", port=0)
    b.open()
    try:
        c = udp_client.SimpleUDPClient("127.0.0.1", b.port)
        body = "72057594037931101"
        for fr in range(3):
            for k, name in enumerate(V2_NAMES):
                state = "Inferred" if name == "ThumbLeft" else "NotTracked" if name == "ThumbRight" else "Tracked"
                c.send_message(f"/bodies/{body}/joints/{name}", [f32(0.1 * k), f32(fr), f32(1.5), state])
            c.send_message(f"/bodies/{body}/hands/Left", ["Open"])
        frames = collect(b, 3)
        assert len(frames) == 3 and b.primary == body
        sk = b.topology.skeleton
        assert sk.joint_count == 25
        for k, name in enumerate(V2_NAMES):
            np.testing.assert_array_equal(frames[2].positions[sk.index(name)], [f32(0.1 * k), 2.0, 1.5])
        assert frames[0].confidence[sk.index("ThumbLeft")] == 0.5
        assert frames[0].confidence[sk.index("ThumbRight")] == 0.0
        assert b.ignored >= 3  # the hand-state messages
    finally:
        b.close()


def test_nimate_slashless_addresses_and_sync():
    b = OscKinectBridge("nimate", port=0)
    b.open()
    try:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        names = ["Head", "Neck", "Torso", "Left_Shoulder", "Left_Elbow", "Left_Hand", "Right_Shoulder",
                 "Right_Elbow", "Right_Hand", "Left_Hip", "Left_Knee", "Left_Foot", "Right_Hip", "Right_Knee",
                 "Right_Foot"]
        v1 = ["Head", "ShoulderCenter", "Spine", "ShoulderLeft", "ElbowLeft", "HandLeft", "ShoulderRight",
              "ElbowRight", "HandRight", "HipLeft", "KneeLeft", "FootLeft", "HipRight", "KneeRight", "FootRight"]
        for fr in range(2):
            for k, name in enumerate(names[:10]):  # a partial frame: the sync marker ends it
                args = [f32(k), f32(fr), f32(-k)] + ([1.0, 0.0, 0.0, 0.0] if k % 2 else [])
                sock.sendto(oscwire.encode_message(name, *args), ("127.0.0.1", b.port))
            sock.sendto(oscwire.encode_message("Head_2", 9.0, 9.0, 9.0), ("127.0.0.1", b.port))
            sock.sendto(oscwire.encode_message("/NI_mate_sync", "sync"), ("127.0.0.1", b.port))
        frames = collect(b, 2)
        assert len(frames) == 2
        sk = b.topology.skeleton
        for k in range(10):
            np.testing.assert_array_equal(frames[1].positions[sk.index(v1[k])], [k, 1.0, -k])
        assert frames[1].confidence[sk.index("FootRight")] == 0.0
        assert set(b.people) == {1, 2}
        p2 = collect(b.people[2], 2)
        np.testing.assert_array_equal(p2[-1].positions[sk.index("Head")], [9.0, 9.0, 9.0])
    finally:
        b.close()


def test_oscwire_decodes_python_osc_bundles():
    bb = osc_bundle_builder.OscBundleBuilder(osc_bundle_builder.IMMEDIATELY)
    for addr, args in (("/a", [1, 2.5, "x"]), ("/b/c", [True, b"\x01\x02\x03"])):
        mb = osc_message_builder.OscMessageBuilder(address=addr)
        for a in args:
            mb.add_arg(a)
        bb.add_content(mb.build())
    msgs = oscwire.decode(bb.build().dgram)
    assert [m.address for m in msgs] == ["/a", "/b/c"]
    assert msgs[0].args == (1, 2.5, "x") and msgs[1].args == (True, b"\x01\x02\x03")
    with pytest.raises(oscwire.OscError):
        oscwire.decode(b"#bundle\x00" + b"\x00" * 8 + b"\x00\x00\x00\x40abc")


def test_port_in_use_reports_lost_with_reason():
    hold = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    hold.bind(("127.0.0.1", 0))
    try:
        b = OscKinectBridge("osceleton", port=hold.getsockname()[1])
        b.open()
        b.poll(time.monotonic())
        assert b.status.state == LOST and "cannot listen" in b.status.reason
        b.close()
    finally:
        hold.close()


def test_forget_drops_a_person_and_a_returning_id_starts_afresh():
    """A bridge that runs for months must not keep every visitor it ever tracked."""
    bridge = OscKinectBridge("osceleton", port=0)
    t = 10.0
    for user in (1, 2):
        for k, name in enumerate(OPENNI):
            data = oscwire.encode_message("/joint", name, user, *joint_value(user, k, 0), 1.0)
            bridge.handle_datagram(data, t)
    bridge.poll(t + 1.0)  # its frame timeout flushes both people's frames
    assert set(bridge.people) == {1, 2}
    old = bridge.people[1]
    assert bridge.forget(1) and not bridge.forget(1)
    assert set(bridge.people) == {2} and old.status.state == LOST
    for k, name in enumerate(OPENNI):
        bridge.handle_datagram(oscwire.encode_message("/joint", name, 1, *joint_value(1, k, 1), 1.0), t + 2.0)
    bridge.poll(t + 3.0)
    assert bridge.people[1] is not old and len(bridge.people[1].poll(t + 3.0)) == 1
