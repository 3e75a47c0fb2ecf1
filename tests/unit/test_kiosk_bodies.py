"""What the kiosk reads from a tracked body: body parts per device, holding still,
the cycle gestures, how well a body is seen."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from animesh.app.kiosk.bodies import (
    RAISE_SECONDS,
    Gesture,
    Stillness,
    body_map,
    hands_raised,
    in_middle,
    tracking,
)
from animesh.app.kiosk.visitors import Move, Visitor
from animesh.devices import joint_sets
from animesh.devices.leap import leap_topology
from animesh.devices.source import Topology

SETS = {"kinect-v1": joint_sets.KINECT_V1, "kinect-v2": joint_sets.KINECT_V2,
        "azure-kinect": joint_sets.AZURE_KINECT, "unity-humanoid": joint_sets.UNITY_HUMANOID}


def topology(name: str) -> Topology:
    units = 0.001 if name == "azure-kinect" else 1.0
    return Topology(joint_sets.skeleton(SETS[name]), units=units, kind="positions")


@pytest.mark.parametrize("name", sorted(SETS))
def test_every_body_part_is_one_tree_rooted_where_the_body_is(name):
    topo = topology(name)
    bm = body_map(topo)
    sk = topo.skeleton
    assert {"arms", "legs", "upper_body", "all"} <= set(bm.parts)
    for part in ("arms", "legs", "upper_body"):
        names = bm.parts[part]
        idx = [sk.index(n) for n in names]
        root = idx[0]
        # Every joint but the first hangs off another joint of the part: one connected tree.
        for j in idx[1:]:
            assert int(sk.parent[j]) in idx, (part, sk.names[j])
        assert sum(1 for j in idx if int(sk.parent[j]) == root) >= 2  # two limbs leave the root
    assert bm.head is not None and bm.hands is not None and bm.root is not None


def test_a_leap_offers_its_hands_and_any_skeleton_all():
    bm = body_map(leap_topology())
    assert bm.leap and "hands" in bm.parts and bm.parts["hands"][0] == "right_palm"
    rig = Topology(joint_sets.skeleton([("a", None, (0, 0, 0)), ("b", "a", (0, 1, 0))]), kind="positions")
    assert list(body_map(rig).parts) == ["all"]


def child_pose(visitor: Visitor, t: float, bm):
    """The visitor's joints at t, as the bridge decodes them into Kinect v1 (metres)."""
    joints = visitor.joints(t)
    pos = np.zeros((len(bm.names), 3))
    conf = np.zeros(len(bm.names), np.float32)
    names = {n: i for i, n in enumerate(bm.names)}
    for raw, xyz in joints.items():
        j = names[joint_sets.OPENNI_TO_V1[raw]]
        pos[j], conf[j] = xyz, 1.0
    hc, hl, hr = names["HipCenter"], names["HipLeft"], names["HipRight"]
    pos[hc], conf[hc] = 0.5 * (pos[hl] + pos[hr]), 1.0
    return pos, conf


def test_raised_hands_a_pump_is_a_gesture_a_held_pose_is_not():
    bm = body_map(topology("kinect-v1"))
    pump = Visitor(1, 0.0, [Move("hold", 1.0), Move("raise", 0.6), Move("hold", 1.0), Move("hold", 3.0, pose="up"),
                            Move("hold", 1.0)], seed=3)
    g = Gesture(bm, "raise_both_hands")
    events, busy = [], []
    for k in range(int(pump.leave * 30)):
        t = k / 30
        pos, conf = child_pose(pump, t, bm)
        if g.update(t, pos, conf):
            events.append(t)
        busy.append((t, g.busy))
    # One event: the pump, as the hands come down; holding "up" for 3 s is a pose.
    assert len(events) == 1 and 1.6 <= events[0] <= 1.7
    assert any(b for t, b in busy if 1.0 < t < 1.6)            # while the hands are up: maybe a gesture
    assert not any(b for t, b in busy if 2.6 + RAISE_SECONDS + 0.1 < t < 5.6)  # held longer: not


def test_a_step_sideways_is_a_gesture_once_per_step():
    bm = body_map(topology("kinect-v1"))
    v = Visitor(1, 0.0, [Move("hold", 1.0), Move("step", 0.8, dx=0.45), Move("hold", 1.0),
                         Move("step", 0.8, dx=0.1), Move("hold", 1.0)], seed=4)
    g = Gesture(bm, "step_sideways", step=0.35)
    events = [k / 30 for k in range(int(v.leave * 30)) if g.update(k / 30, *child_pose(v, k / 30, bm))]
    assert len(events) == 1 and 1.0 < events[0] < 1.8


@settings(max_examples=40, deadline=None)
@given(frac=st.floats(0.0, 0.99), radius=st.floats(0.05, 0.2), seed=st.integers(0, 2 ** 16))
def test_stillness_counts_while_every_joint_stays_within_the_radius(frac, radius, seed):
    # Two samples of a joint jittered by at most j per axis lie at most 2·sqrt(3)·j apart.
    jitter = frac * radius / (2 * np.sqrt(3))
    rng = np.random.default_rng(seed)
    base = rng.normal(size=(6, 3))
    s = Stillness(list(range(6)), radius)
    for k in range(60):
        held = s.update(k / 30, base + rng.uniform(-jitter, jitter, base.shape))
    # Jitter inside the radius: still since the first frame.
    assert held == pytest.approx(59 / 30)
    moved = base.copy()
    moved[3] += [radius * 1.01, 0, 0]
    assert s.update(61 / 30, moved + 2 * jitter) == 0.0  # one joint out: it starts again


def test_how_well_a_body_is_seen():
    bm = body_map(topology("kinect-v1"))
    v = Visitor(1, 0.0, [Move("hold", 1.0, pose="wide")], z=2.2, seed=1)
    pos, conf = child_pose(v, 0.5, bm)
    assert tracking(bm, pos, conf, far=3.5) == ""
    assert hands_raised(bm, pos, conf) is False and in_middle(bm, pos, conf)
    far = pos.copy()
    far[:, 2] += 2.0
    assert tracking(bm, far, conf, far=3.5) == "far"
    half = conf.copy()
    half[bm.core[: len(bm.core) // 2 + 1]] = 0.0
    assert tracking(bm, pos, half, far=3.5) == "poor"
    side = pos.copy()
    side[:, 0] += 1.5
    assert not in_middle(bm, side, conf)
