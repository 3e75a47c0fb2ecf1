"""A non-finite or absurd value from a device is a counted fault for its frame only; the route
goes on with the next good frame. Real peers on loopback (python-osc), and garbage
fed straight into the datagram decoders as a property."""
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from pythonosc import osc_bundle_builder, osc_message_builder, udp_client

from animesh.devices import oscwire
from animesh.devices.live import LiveSource
from animesh.devices.osc_kinect import MAX_PEOPLE, OscKinectBridge
from animesh.devices.source import LIVE, PLAUSIBLE_POSITION_M, PLAUSIBLE_TIME_S, Topology
from animesh.devices.vmc import VmcSource
from support.devtools import collect
from support.osc_peer import OPENNI, send_osceleton_frame


def _vmc_bundle(t, root=(0.0, 1.0, 0.0), bone_angle=0.1):
    """A bundle as VMC senders make it; floats go as OSC doubles, so 1e300 is sent as it is."""
    bb = osc_bundle_builder.OscBundleBuilder(osc_bundle_builder.IMMEDIATELY)
    rows = [("/VMC/Ext/T", [t]), ("/VMC/Ext/Root/Pos", ["root", *root, 0.0, 0.0, 0.0, 1.0]),
            ("/VMC/Ext/Bone/Pos", ["Head", 0.0, 0.1, 0.0, 0.0, math.sin(bone_angle), 0.0, math.cos(bone_angle)])]
    for addr, args in rows:
        mb = osc_message_builder.OscMessageBuilder(address=addr)
        for a in args:
            mb.add_arg(a, "d" if isinstance(a, float) else None)
        bb.add_content(mb.build())
    return bb.build()


def test_one_nan_time_costs_one_vmc_frame_and_the_route_stays_live():
    src = VmcSource(port=0)
    src.open()
    try:
        c = udp_client.SimpleUDPClient("127.0.0.1", src.port)
        for t in (10.0, 10.1, 10.2):
            c.send(_vmc_bundle(t))
        assert len(collect(src, 3)) == 3
        c.send(_vmc_bundle(float("nan")))
        c.send(_vmc_bundle(1e300))  # finite, but no clock reads that
        for t in (10.4, 10.5, 10.6):
            c.send(_vmc_bundle(t))
        after = collect(src, 3)
        assert len(after) == 3, src.status
        assert [round(f.t_device, 6) for f in after] == [10.4, 10.5, 10.6]
        assert src.status.faults == 2 and "/VMC/Ext/T" in src.status.last_fault
        assert src.status.state == LIVE
    finally:
        src.close()


def test_an_absurd_vmc_position_is_refused_and_the_bone_keeps_its_last_good_value():
    src = VmcSource(port=0)
    src.open()
    try:
        c = udp_client.SimpleUDPClient("127.0.0.1", src.port)
        c.send(_vmc_bundle(1.0, root=(0.5, 1.0, 0.0)))
        c.send(_vmc_bundle(1.1, root=(1e38, 1.0, 0.0)))
        c.send(_vmc_bundle(1.2, root=(0.25, 1.0, 0.0)))
        frames = collect(src, 3)
        assert len(frames) == 3
        roots = [f.translations[0][0] for f in frames]
        assert roots == [-0.5, -0.5, -0.25]  # Unity's x is mirrored; the absurd value never lands
        assert src.status.faults == 1 and "beyond" in src.status.last_fault
    finally:
        src.close()


def test_osceleton_absurd_user_id_and_coordinates_are_not_a_performer():
    b = OscKinectBridge("osceleton", port=0)
    b.open()
    try:
        c = udp_client.SimpleUDPClient("127.0.0.1", b.port)
        for name in OPENNI:
            c.send_message("/joint", [name, 2147483647, 1e38, 1e38, 1e38, 1.0])
        for name in OPENNI:
            c.send_message("/joint", [name, 3, 1e38, -1e38, 1e38, 1.0])  # a plausible id, absurd values
        send_osceleton_frame(c, 1, 0)
        send_osceleton_frame(c, 1, 1)
        frames = collect(b, 2)
        assert len(frames) == 2 and b.primary == 1 and set(b.people) == {1}, b.people
        # (joints the bridge never sent are absent: NaN with confidence 0)
        assert all(np.all(np.abs(f.positions[f.confidence > 0]) < PLAUSIBLE_POSITION_M) for f in frames)
        assert all(np.all(np.isnan(f.positions[f.confidence == 0])) for f in frames)
        assert b.status.faults >= 2 * len(OPENNI) and b.status.state == LIVE
    finally:
        b.close()


def test_kinectv2_body_ids_cannot_grow_the_people_without_bound():
    b = OscKinectBridge("kinectv2-osc", port=0)
    msgs = []
    for body in range(3 * MAX_PEOPLE):
        msgs.append(oscwire.encode_message(f"/bodies/{7200000 + body}/joints/SpineBase", 0.0, 1.0, 2.0, "Tracked"))
    for m in msgs:
        b.handle_datagram(m, 1.0)
        b.poll(2.0)  # past the frame timeout: each body's frame is flushed
    assert len(b.people) <= MAX_PEOPLE
    assert b.status.faults == 0 or "already following" in b.status.last_fault


class _Probe(LiveSource):
    def _start(self):
        self.link(True)

    def _stop(self):
        pass


def test_live_source_refuses_implausible_frames_and_takes_the_next_good_one():
    from animesh.devices.joint_sets import KINECT_V1, skeleton
    src = _Probe("probe", Topology(skeleton(KINECT_V1), units=0.001, kind="positions"))
    src.open()
    j = src.topology.skeleton.joint_count
    good = np.zeros((j, 3))
    assert src.emit(1.0, 1.0, positions=good)
    assert not src.emit(2.0 * PLAUSIBLE_TIME_S, 1.1, positions=good)
    assert not src.emit(1.2, 1.2, positions=np.full((j, 3), 2e6))  # 2 km in millimetres
    assert not src.emit(float("inf"), 1.3, positions=good)
    assert src.emit(1.4, 1.4, positions=good + 500.0)  # half a metre: fine
    frames = src.poll(1.4)
    assert [f.t_device for f in frames] == [1.0, 1.4]
    assert src.status.faults == 3


_VMC_ADDRESSES = ["/VMC/Ext/Root/Pos", "/VMC/Ext/Bone/Pos", "/VMC/Ext/OK", "/VMC/Ext/Nope"]
_ODD_FLOATS = st.sampled_from([float("nan"), float("inf"), -float("inf"), 3e38, -3e38, 1e20, 0.0, -0.0, 1e-45])
_ARG = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32), _ODD_FLOATS,
                 st.integers(-2 ** 31, 2 ** 31 - 1), st.sampled_from(["root", "Head", "Hips", "", "x" * 40]))
GOOD_T = 1000.0
# Sender times of the garbage stay clear of GOOD_T: a time just after it would make the good
# frame out of order, which is right, not a fault that stuck.
_T_ARG = st.one_of(_ODD_FLOATS, st.floats(width=32).filter(lambda x: not 990.0 <= x <= 1010.0))
_MESSAGE = st.one_of(
    st.builds(lambda a, args: oscwire.encode_message(a, *args), st.sampled_from(_VMC_ADDRESSES),
              st.lists(_ARG, max_size=9)),
    st.builds(lambda t: oscwire.encode_message("/VMC/Ext/T", t), _T_ARG))
_DATAGRAM = st.one_of(_MESSAGE, st.lists(_MESSAGE, min_size=1, max_size=6).map(oscwire.encode_bundle),
                      st.binary(max_size=120))


@settings(max_examples=150, deadline=None)
@given(st.lists(_DATAGRAM, min_size=1, max_size=8))
def test_vmc_garbage_never_raises_and_the_next_good_frame_goes_through(datagrams):
    src = VmcSource(port=0)
    src.open()
    try:
        t = 100.0
        for d in datagrams:
            src.handle_datagram(d, t)
        src.poll(t)
        bone = oscwire.encode_message("/VMC/Ext/Bone/Pos", "Head", 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0)
        good = oscwire.encode_bundle([oscwire.encode_message("/VMC/Ext/T", GOOD_T), bone])
        src.handle_datagram(good, t + 1.0)
        frames = src.poll(t + 1.0)
    finally:
        src.close()
    assert frames and frames[-1].t_device == GOOD_T
    assert all(np.all(np.isfinite(f.rotations)) and np.all(np.abs(f.translations) <= PLAUSIBLE_POSITION_M)
               for f in frames)


_OSC_ADDRESSES = ["/joint", "/new_user", "/new_skel", "/lost_user", "/joint/head/1", "/nope"]
_JOINT_ARGS = st.tuples(st.sampled_from(OPENNI + ["", "bogus", "l_hand"]),
                        st.one_of(st.integers(-2 ** 31, 2 ** 31 - 1), st.sampled_from([1, 2, 3, 255, 256])),
                        _ARG, _ARG, _ARG).map(list)
_OSC_MESSAGE = st.one_of(
    st.builds(lambda args: oscwire.encode_message("/joint", *args), _JOINT_ARGS),
    st.builds(lambda a, args: oscwire.encode_message(a, *args), st.sampled_from(_OSC_ADDRESSES),
              st.lists(_ARG, max_size=6)))
_OSC_DATAGRAM = st.one_of(_OSC_MESSAGE, st.lists(_OSC_MESSAGE, min_size=1, max_size=8).map(oscwire.encode_bundle),
                          st.binary(max_size=120))


@settings(max_examples=100, deadline=None)
@given(st.lists(_OSC_DATAGRAM, min_size=1, max_size=10))
def test_osceleton_garbage_never_raises_and_the_next_good_frame_of_a_person_goes_through(datagrams):
    b = OscKinectBridge("osceleton", port=0)
    b.open()
    try:
        t = 100.0
        for d in datagrams:
            b.handle_datagram(d, t)
        b.poll(t + 1.0)  # the garbage's partial frames time out
        good = [oscwire.encode_message("/joint", name, 1, 0.1 * k, 0.5, 2.0) for k, name in enumerate(OPENNI)]
        b.handle_datagram(oscwire.encode_bundle(good), t + 2.0)
        b.poll(t + 2.0)
        person = b.people.get(1)
        frames = person.poll(t + 2.0) if person is not None else []
    finally:
        b.close()
    assert frames, b.status
    sk = b.topology.skeleton
    np.testing.assert_allclose(frames[-1].positions[sk.index("Head")], [0.0, 0.5, 2.0], atol=1e-6)
    assert len(b.people) <= MAX_PEOPLE
    assert all(np.all(np.isfinite(f.positions[f.confidence > 0])) for f in frames)  # absent joints: confidence 0
