"""Feet that stay planted (the paper's next step: end-effector IK, no foot skate): a pass after
retargeting that finds the source's foot contacts and holds the target's feet still while in
contact with two-bone IK on each leg (hip, knee, ankle).

A source foot is in contact at a frame when it is near the floor (its height above its own
lowest height over the clip under ``HEIGHT_SHARE`` of the source's leg length) and slow (its
speed under ``SPEED_SHARE`` leg lengths per second). During a contact the target ankle is held
where it was when the contact began: the knee bends (law of cosines, in the leg's own bend
plane) and the hip turns (shortest arc) so the ankle reaches that point; everything below the
knee turns with it. Legs are found by name (``LeftUpLeg, LeftLeg, LeftFoot`` and the right
ones), on both sides the same.
"""
from __future__ import annotations

import numpy as np

from animesh.components import quat
from animesh.systems.fk import forward_kinematics

HEIGHT_SHARE = 0.05
SPEED_SHARE = 0.2
LEGS = (("LeftUpLeg", "LeftLeg", "LeftFoot"), ("RightUpLeg", "RightLeg", "RightFoot"))


def _indices(skeleton, names):
    try:
        return [skeleton.index(n) for n in names]
    except KeyError:
        return None


def foot_contacts(clip, leg, times) -> np.ndarray | None:
    """(T,) bool: whether the source foot of ``leg`` (hip, knee, ankle names) is in contact at
    ``times`` (nearest source frame), or None when the source has no such leg."""
    idx = _indices(clip.skeleton, leg)
    if idx is None:
        return None
    wp = clip.world_positions
    if wp is None:
        wp = forward_kinematics(clip.skeleton, None, clip.local_rotations, clip.local_translations)[0]
    rest = forward_kinematics(clip.skeleton)[0][idx]
    length = float(np.linalg.norm(np.diff(rest, axis=0), axis=1).sum())
    foot = wp[:, idx[2]]
    t = np.asarray(clip.times, np.float64) - float(clip.times[0])
    height = foot[:, 1] - np.nanmin(foot[:, 1])
    speed = np.zeros(len(t))
    if len(t) > 1:
        speed[1:] = np.linalg.norm(np.diff(foot, axis=0), axis=1) / np.maximum(np.diff(t), 1e-9)
        speed[0] = speed[1]
    on = (height < HEIGHT_SHARE * length) & (speed < SPEED_SHARE * length)
    frame = np.clip(np.searchsorted(t, np.asarray(times) - 1e-9), 0, len(t) - 1)
    return on[frame]


def _turn(q, pts, rots, centre, sub):
    """Apply the world rotation q (4,) about ``centre`` to the joints ``sub`` of one pose."""
    m = quat.to_matrix(q)
    pts[sub] = (pts[sub] - centre) @ m.T + centre
    rots[sub] = quat.multiply(np.broadcast_to(q, rots[sub].shape), rots[sub])


def plant_feet(skeleton, clip, times, world_positions, world_rotations):
    """World positions (T, J, 3) and rotations (T, J, 4) with each leg's ankle held during the
    source's contacts (new arrays), and the legs planted (names of their ankles)."""
    wp = np.array(world_positions, np.float64)
    wr = np.array(world_rotations, np.float64)
    children = [[] for _ in range(skeleton.joint_count)]
    for j, p in enumerate(skeleton.parent):
        if p >= 0:
            children[int(p)].append(j)

    def subtree(j):
        out, stack = [], [j]
        while stack:
            k = stack.pop()
            out.append(k)
            stack.extend(children[k])
        return np.array(sorted(out))

    planted = []
    for leg in LEGS:
        idx = _indices(skeleton, leg)
        contact = foot_contacts(clip, leg, times)
        if idx is None or contact is None:
            continue
        hip, knee, ankle = idx
        below_hip, below_knee = subtree(hip), subtree(knee)
        a = np.linalg.norm(wp[0, knee] - wp[0, hip])
        b = np.linalg.norm(wp[0, ankle] - wp[0, knee])
        goal = None
        for i in range(len(times)):
            if not contact[i]:
                goal = None
                continue
            if goal is None:
                goal = wp[i, ankle].copy()
                continue
            h, k, f = wp[i, hip], wp[i, knee], wp[i, ankle]
            d = float(np.clip(np.linalg.norm(goal - h), abs(a - b) + 1e-9, a + b - 1e-9))
            # The knee's interior angle that puts the ankle at distance d from the hip.
            want = np.arccos(np.clip((a * a + b * b - d * d) / (2 * a * b), -1.0, 1.0))
            u, v = h - k, f - k
            now = np.arccos(np.clip(np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v)), -1.0, 1.0))
            axis = np.cross(u, v)
            if np.linalg.norm(axis) < 1e-12:
                axis = np.cross(u, [1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 * np.linalg.norm(u) else np.cross(u, [0, 0, 1.0])
            axis = axis / np.linalg.norm(axis)
            _turn(quat.from_axis_angle(axis, want - now), wp[i], wr[i], k.copy(), below_knee)
            _turn(quat.between(wp[i, ankle] - h, goal - h), wp[i], wr[i], h.copy(), below_hip)
        planted.append(leg[2])
    return wp, wr, planted


def contact_slide(clip, skeleton, times, world_positions) -> float:
    """The largest distance a target ankle moves from where a source contact began, over every
    contact of both legs (metres in the target's units)."""
    worst = 0.0
    for leg in LEGS:
        idx = _indices(skeleton, leg)
        contact = foot_contacts(clip, leg, times)
        if idx is None or contact is None:
            continue
        start = None
        for i in range(len(times)):
            if not contact[i]:
                start = None
                continue
            p = world_positions[i, idx[2]]
            if start is None:
                start = p
            worst = max(worst, float(np.linalg.norm(p - start)))
    return worst
