"""EngineFeed (a live source as the engine loop consumes it: times untouched) and arm_chains (which chains of a
device's topology drive a two-armed puppet)."""
import json
import time

import numpy as np
import pytest

from animesh.components.skeleton import Skeleton
from animesh.devices import joint_sets
from animesh.devices.joint_sets import arm_chains, skeleton
from animesh.devices.live import EngineFeed, LiveSource, wait_for_topology
from animesh.devices.rig_simulator import default_joints
from animesh.devices.serial_rig import RigHello
from animesh.devices.source import LIVE, STALLED, Topology


class _Manual(LiveSource):
    def _start(self):
        self.link(True)

    def _stop(self):
        pass


def _kinect_source():
    s = _Manual("m", Topology(skeleton(joint_sets.KINECT_V1), kind="positions"))
    s.open()
    return s


def test_a_live_frame_keeps_its_device_time_and_gains_its_arrival():
    src = _kinect_source()
    feed = EngineFeed(src, smooth=False)
    base = time.monotonic() - 0.2
    pos = np.tile(np.arange(20.0)[:, None], (1, 3))
    arrivals = [base, base + 0.033, base + 0.066, base + 0.1]
    for k, a in enumerate(arrivals):
        assert src.emit(1000.0 + k, a, positions=pos + k)  # device clock: seconds since boot
    frames = feed.poll(5.0)  # the engine's time is 5 s: nothing here maps onto it
    assert [f.t_device for f in frames] == [1000.0, 1001.0, 1002.0, 1003.0]
    assert [f.t_arrival for f in frames] == pytest.approx(arrivals)
    assert frames[3].positions[0, 0] == 3.0
    assert feed.arrival_clock() == pytest.approx(time.monotonic(), abs=1.0)
    assert feed.status is src.status and feed.status.state == LIVE and feed.name == "m"
    # A device restart (its clock back by more than two seconds) goes through; a frame a little
    # older than the last is out of order (a fault).
    assert src.emit(3.0, time.monotonic(), positions=pos)
    assert not src.emit(2.5, time.monotonic(), positions=pos)
    assert [f.t_device for f in feed.poll(6.0)] == [3.0] and src.status.faults == 1


def test_feed_polls_its_source_on_the_wall_clock_so_stalls_show():
    src = _kinect_source()
    feed = EngineFeed(src)
    src.emit(1.0, time.monotonic() - 2.0, positions=np.zeros((20, 3)))
    feed.poll(0.01)  # simulated time barely started; the source has been quiet for 2 s
    assert feed.status.state == STALLED


def test_feed_holds_a_joint_that_drops_out():
    src = _kinect_source()
    feed = EngineFeed(src, smooth=False)
    sk = src.topology.skeleton
    hand = sk.index("HandLeft")
    pos = np.ones((20, 3))
    conf = np.ones(20, np.float32)
    now = time.monotonic()
    src.emit(0.0, now - 0.02, positions=pos * 2, confidence=conf)
    lost = conf.copy()
    lost[hand] = 0.0
    src.emit(0.1, now - 0.01, positions=np.where(np.arange(20)[:, None] == hand, 0.0, pos * 3), confidence=lost)
    f0, f1 = feed.poll(1.0)
    assert f1.positions[hand].tolist() == [2.0, 2.0, 2.0]  # held, not snapped to the origin
    assert f1.positions[0].tolist() == [3.0, 3.0, 3.0] and f1.confidence[hand] == 0.0


def test_feed_smooths_jitter():
    src = _kinect_source()
    feed = EngineFeed(src)
    rng = np.random.default_rng(1)
    t0 = time.monotonic() - 2.0
    for k in range(60):
        src.emit(k / 30, t0 + k / 30, positions=1.0 + 0.01 * rng.standard_normal((20, 3)))
    out = np.array([f.positions for f in feed.poll(10.0)])
    assert np.std(out[30:], axis=0).mean() < 0.5 * 0.01


@pytest.mark.parametrize("set_name, left", [
    ("kinect-v1", ["ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft"]),
    ("kinect-v2", ["ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft"]),
    ("azure-kinect", ["SHOULDER_LEFT", "ELBOW_LEFT", "WRIST_LEFT", "HAND_LEFT"]),
    ("unity-humanoid", ["LeftUpperArm", "LeftLowerArm", "LeftHand"]),
    ("leap-hands", ["left_palm", "left_index_mcp", "left_index_pip", "left_index_dip", "left_index_tip"]),
])
def test_arm_chains_of_the_device_joint_sets(set_name, left):
    sk = skeleton(joint_sets.SETS[set_name])
    found = arm_chains(Topology(sk))
    assert found and found[0][0] == left
    right = found[0][1]
    assert len(right) == len(left) and all(("right" in n.lower()) for n in right)
    rest = sk.rest_world()[0]
    for chain in found[0]:
        sk.chain(chain)  # parent → child, or this raises
    # The two chains are mirror images in the rest pose (x negated).
    np.testing.assert_allclose(rest[[sk.index(n) for n in right]] * [-1, 1, 1],
                               rest[[sk.index(n) for n in left]], atol=1e-12)


def test_arm_chains_by_openni_and_cmu_names():
    rows = [("torso", None, (0, 1, 0))]
    for side, sx in (("l_", 1), ("r_", -1)):
        rows += [(f"{side}shoulder", "torso", (0.2 * sx, 0.3, 0)), (f"{side}elbow", f"{side}shoulder", (0.3 * sx, 0, 0)),
                 (f"{side}hand", f"{side}elbow", (0.3 * sx, 0, 0))]
    assert arm_chains(skeleton(rows))[0] == (["l_shoulder", "l_elbow", "l_hand"], ["r_shoulder", "r_elbow", "r_hand"])


def test_arm_chains_of_a_rig_is_its_longest_chain():
    hello = RigHello.from_json(json.dumps({"name": "r", "joints": default_joints(5)}))
    (left, right), = arm_chains(hello.topology())
    assert left == right == [f"seg{i}" for i in range(5)]
    # A branching rig: the trunk's longest path, and the other branch from where it leaves.
    sk = Skeleton(["a", "b", "c", "d", "e", "f"], np.array([-1, 0, 1, 2, 1, 4]), np.zeros((6, 3)))
    (left, right), = arm_chains(sk)
    assert left == ["a", "b", "c", "d"] and right == ["b", "e", "f"]
    assert arm_chains(Skeleton(["only"], np.array([-1]), np.zeros((1, 3)))) == []


def test_wait_for_topology():
    s = _Manual("rig", Topology(Skeleton([], np.zeros(0), np.zeros((0, 3)))))
    assert wait_for_topology(s, timeout=0.05) is False
    s.topology = Topology(skeleton(joint_sets.KINECT_V1))
    assert wait_for_topology(s, timeout=0.05) is True


def test_feed_on_a_given_clock_polls_on_that_clock():
    """EngineFeed(clock=...): a simulation that feeds a live source on its own timeline (the
    kiosk's soak) gets the same stall logic on that timeline, and says it is the clock the
    arrivals are on (what ingest maps them from)."""
    now = [100.0]
    src = _kinect_source()
    feed = EngineFeed(src, smooth=False, clock=lambda: now[0])
    pos = np.zeros((20, 3))
    for k in range(3):
        assert src.emit(7.0 + k / 30, 100.0 + k / 30, positions=pos)
    now[0] = 100.1
    frames = feed.poll(0.0)
    assert [f.t_device for f in frames] == pytest.approx([7.0, 7.0 + 1 / 30, 7.0 + 2 / 30])
    assert feed.arrival_clock() == 100.1 and feed.status.state == LIVE
    now[0] = 103.0  # three simulated seconds without a frame: stalled, whatever the wall clock says
    assert feed.poll(0.0) == [] and feed.status.state == STALLED
