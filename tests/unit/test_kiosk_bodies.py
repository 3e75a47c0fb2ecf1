"""What the kiosk reads from a tracked body: body parts per device, holding still,
the cycle gestures, how well a body is seen."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from animesh.app.kiosk.bodies import (
    SKIP_HOLD,
    Gesture,
    device_range,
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


def test_the_skip_gesture_is_joined_hands_held_up_never_a_pump():
    bm = body_map(topology("kinect-v1"))
    # Pumps of joined hands (shorter than the hold), arms held up apart (a pose that picks a
    # part), then joined hands held up for a second: one event, SKIP_HOLD after they joined.
    pumps = [m for _ in range(4) for m in (Move("raise", 0.4), Move("hold", 0.4))]
    v = Visitor(1, 0.0, [Move("hold", 1.0), *pumps, Move("hold", 3.0, pose="up"), Move("hold", 0.5),
                         Move("raise", 1.2), Move("hold", 1.0)], seed=3, sway=0.04)
    g = Gesture(bm, "raise_both_hands")
    events, busy = [], []
    for k in range(int(v.leave * 30)):
        t = k / 30
        pos, conf = child_pose(v, t, bm)
        if g.update(t, pos, conf):
            events.append(t)
        busy.append((t, g.busy))
    joined = 1.0 + 3.2 + 3.0 + 0.5
    assert len(events) == 1 and joined + SKIP_HOLD - 0.05 <= events[0] <= joined + SKIP_HOLD + 0.1, events
    assert any(b for t, b in busy if joined < t < joined + SKIP_HOLD)   # joined, not yet held: a dwell waits
    assert not any(b for t, b in busy if 4.3 < t < 7.1)                  # arms up apart: no gesture at all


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
    # A joint jittered by at most j per axis stays within sqrt(3)·j of any average of its samples.
    jitter = frac * radius / np.sqrt(3)
    rng = np.random.default_rng(seed)
    base = rng.normal(size=(6, 3))
    s = Stillness(list(range(6)), radius)
    for k in range(60):
        held = s.update(k / 30, base + rng.uniform(-jitter, jitter, base.shape))
    # Jitter inside the radius: still since the first frame.
    assert held == pytest.approx(59 / 30)
    moved = base.copy()
    moved[3] += [radius * 12, 0, 0]
    assert s.update(61 / 30, moved) == 0.0                   # one joint moved away: it starts again
    assert s.update(61 / 30, moved, which=[0, 1, 2]) > 1.9   # ... unless the part does not bind it


def test_a_swaying_child_holds_still_and_a_walking_one_does_not():
    bm = body_map(topology("kinect-v1"))
    v = Visitor(1, 0.0, [Move("enter", 1.5), Move("hold", 3.0, pose="wide"), Move("play", 2.0, pose="wide")],
                x=0.3, seed=5, sway=0.05)
    s = Stillness(bm.part_joints("arms"), 0.12, root=bm.root)
    held = {}
    for k in range(int(v.leave * 30)):
        t = k / 30
        held[round(t, 2)] = s.update(t, *child_pose(v, t, bm)[:1])
    # Walking in (arms hanging, the body moving): never still for long; holding a pose with
    # a sway of 5 cm: still from about when the hold began; swinging the arms: not.
    assert max(h for t, h in held.items() if t < 1.4) < 0.6
    assert held[4.4] > 2.0  # (the arms take a few tenths to settle into the pose)
    assert max(h for t, h in held.items() if t > 5.2) < 0.6


def test_holding_still_counts_from_the_frame_the_arms_came_to_rest():
    # Arms swinging about a pose, then frozen in it (swaying by 5 cm): the count starts when
    # the swing stopped, not a few tenths later; stepping aside (the pelvis walks) starts it
    # again, and the pelvis has stood still since the step ended.
    bm = body_map(topology("kinect-v1"))
    v = Visitor(1, 0.0, [Move("hold", 0.5, pose="down"), Move("play", 1.5, pose="wide"), Move("hold", 2.0, pose="wide"),
                         Move("step", 0.4, dx=0.4, pose="wide"), Move("hold", 1.5, pose="wide")], seed=9, sway=0.05)
    s = Stillness(bm.part_joints("arms"), 0.12, root=bm.root)
    held, stood = {}, {}
    for k in range(int(v.leave * 30)):
        t = k / 30
        held[k], stood[k] = s.update(t, *child_pose(v, t, bm)[:1]), s.root_still
    assert held[119] == pytest.approx(119 / 30 - 2.0, abs=0.1)      # frozen at 2.0 s, asked at 3.97 s
    assert max(held[k] for k in range(15, 60)) < 0.6                  # swinging: never still for long
    assert max(held[k] for k in range(126, 133)) < 0.2                # the step
    assert held[176] == pytest.approx(stood[176], abs=0.05) and stood[176] > 1.0


def test_each_device_has_its_range_and_the_config_wins():
    assert device_range("osceleton") == (0.8, 4.0) and device_range("kinectv2-osc") == (0.5, 4.5)
    assert device_range("simulated-osceleton") == (0.8, 4.0)
    assert device_range("azure-kinect", far=3.0) == (0.5, 3.0)
    assert device_range("serial:/dev/ttyACM0") == (0.5, 4.0)


def test_how_well_a_body_is_seen():
    bm = body_map(topology("kinect-v1"))
    v = Visitor(1, 0.0, [Move("hold", 1.0, pose="wide")], z=2.2, seed=1)
    pos, conf = child_pose(v, 0.5, bm)
    assert tracking(bm, pos, conf, far=3.5) == ""
    assert hands_raised(bm, pos, conf) is False and in_middle(bm, pos, conf)
    far = pos.copy()
    far[:, 2] += 2.0
    assert tracking(bm, far, conf, far=3.5) == "far"
    near = pos.copy()
    near[:, 2] -= 1.8
    assert tracking(bm, near, conf, far=3.5, near=0.8) == "near" and tracking(bm, pos, conf, 3.5, 0.8) == ""
    half = conf.copy()
    half[bm.core[: len(bm.core) // 2 + 1]] = 0.0
    assert tracking(bm, pos, half, far=3.5) == "poor"
    side = pos.copy()
    side[:, 0] += 1.5
    assert not in_middle(bm, side, conf)


def test_a_partial_last_frame_keeps_where_the_child_stood():
    # A bridge killed while it sends a frame leaves a partial one (here without the hips):
    # it says nothing about where the child stood, so a child seen mid-view stays mid-view (the
    # kiosk's nap needs that), while a full frame to the side says they moved.
    from types import SimpleNamespace

    from animesh.app.kiosk.bodies import middle_shown
    from animesh.app.kiosk.people import Person

    topo = topology("kinect-v1")
    bm = body_map(topo)
    child = Person("1", SimpleNamespace(topology=topo), lambda: 0.0, far=3.5)
    pos, conf = child_pose(Visitor(1, 0.0, [Move("hold", 1.0, pose="wide")], z=2.2, seed=1), 0.5, bm)
    child.note(SimpleNamespace(positions=pos, confidence=conf))
    assert child.middle
    partial = conf.copy()
    partial[[bm.names.index(n) for n in ("HipCenter", "HipLeft", "HipRight", "Spine")]] = 0.0
    assert not middle_shown(bm, partial) and middle_shown(bm, conf)
    child.note(SimpleNamespace(positions=np.where(partial[:, None] > 0, pos, np.nan), confidence=partial))
    assert child.middle
    side = pos.copy()
    side[:, 0] += 1.5
    child.note(SimpleNamespace(positions=side, confidence=conf))
    assert not child.middle


@settings(max_examples=50, deadline=None)
@given(st.floats(0.001, 0.3), st.integers(1, 8), st.floats(-3, 3), st.floats(-3, 3))
def test_score_smoothing_settles_in_the_same_time_at_any_frame_rate(seconds, n, start, score):
    # A sensor at n times the rate (frames 1/n as far apart) moves a smoothed score as far in
    # the same time; at 30 frames a second each frame moves it SMOOTHING of the way.
    from animesh.app.kiosk.choosing import SMOOTHING, smoothing_share

    one = start + smoothing_share(seconds) * (score - start)
    many = start
    for _ in range(n):
        many += smoothing_share(seconds / n) * (score - many)
    assert abs(one - many) <= 1e-9 * max(1.0, abs(start), abs(score))
    assert abs(smoothing_share(1 / 30) - SMOOTHING) < 1e-12 and smoothing_share(0.0) == 0.0
