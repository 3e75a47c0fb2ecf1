"""The golden comparison (animesh.scenes.golden): what it stores comes back within its rounding,
differences of the size fastmath reordering makes on another CPU pass, and a moved or turned joint
fails with its name, its tick and the amount."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from animesh.scenes.golden import (ANGLE_TOLERANCE, POSITION_TOLERANCE, STORAGE_STEP, body_size, compare_poses,
                                   decode_poses, encode_poses, load_cases, save_cases)

NAMES = ["root", "spine", "head", "hand"]


def poses(seed=0, ticks=30, scale=1.7):
    rng = np.random.default_rng(seed)
    pos = np.cumsum(rng.normal(0, 0.01, (ticks, len(NAMES), 3)), axis=0) * scale
    pos[:, 0] = 0.0                                     # a joint that never moves
    pos[:, 2, 1] += scale                               # the body spans about `scale`
    rot = Rotation.random(ticks * len(NAMES), random_state=seed).as_quat().reshape(ticks, len(NAMES), 4)
    return pos, rot


def test_stored_poses_come_back_within_the_storage_rounding(tmp_path):
    pos, rot = poses()
    body = body_size(pos)
    back_pos, back_rot = decode_poses(encode_poses(pos, rot, body))
    assert np.abs(back_pos - pos).max() <= 0.5 * STORAGE_STEP * body * (1 + 1e-9)
    assert np.abs(back_rot - rot).max() <= 0.5 * STORAGE_STEP * (1 + 1e-9)
    save_cases(tmp_path / "g.npz", {"a": (pos, rot, body)})
    loaded = load_cases(tmp_path / "g.npz")
    assert list(loaded) == ["a"] and loaded["a"][2] == body
    assert compare_poses(loaded["a"][0], loaded["a"][1], pos, rot, NAMES, body).ok


def test_body_size_is_the_largest_extent_over_all_ticks():
    pos = np.zeros((2, 2, 3))
    pos[1, 1] = [0.5, 1.8, -0.2]
    assert body_size(pos) == pytest.approx(1.8)


def test_fastmath_sized_differences_pass():
    pos, rot = poses(1)
    body = body_size(pos)
    rng = np.random.default_rng(7)
    got_pos = pos + rng.normal(0, 1e-9 * body, pos.shape)
    got_rot = rot * (1 + rng.normal(0, 1e-9, rot.shape))
    got_rot[::2] *= -1                                  # q and -q: the same rotation
    cmp = compare_poses(pos, rot, got_pos, got_rot, NAMES, body)
    assert cmp.ok, cmp.summary()
    assert cmp.worst_position[0] < 1e-7 * body and "within tolerance" in cmp.summary()


def test_a_moved_joint_fails_naming_the_joint_the_tick_and_the_amount():
    pos, rot = poses(2)
    body = body_size(pos)
    got = pos.copy()
    got[17, 3, 0] += 5 * POSITION_TOLERANCE * body
    cmp = compare_poses(pos, rot, got, rot, NAMES, body)
    assert not cmp.ok and cmp.positions_over == 1 and cmp.angles_over == 0
    assert cmp.worst_position[1:] == ("hand", 17)
    assert cmp.worst_position[0] == pytest.approx(5 * POSITION_TOLERANCE * body, rel=1e-6)
    assert "hand, tick 17" in cmp.summary() and cmp.first_over[0].startswith("hand at tick 17")


def test_a_turned_joint_fails_by_angle():
    pos, rot = poses(3)
    body = body_size(pos)
    got = rot.copy()
    turn = Rotation.from_rotvec([0.0, 0.0, 10 * ANGLE_TOLERANCE])
    got[4, 1] = (Rotation.from_quat(rot[4, 1]) * turn).as_quat()
    cmp = compare_poses(pos, rot, pos, got, NAMES, body)
    assert not cmp.ok and cmp.angles_over == 1 and cmp.positions_over == 0
    assert cmp.worst_angle[1:] == ("spine", 4)
    assert cmp.worst_angle[0] == pytest.approx(10 * ANGLE_TOLERANCE, rel=0.05)


def test_nan_and_other_shapes_are_differences():
    pos, rot = poses(4)
    body = body_size(pos)
    bad = pos.copy()
    bad[3, 2] = np.nan
    cmp = compare_poses(pos, rot, bad, rot, NAMES, body)
    assert not cmp.ok and cmp.worst_position[1:] == ("head", 3)
    short = compare_poses(pos, rot, pos[:-1], rot[:-1], NAMES, body)
    assert not short.ok and "30 ticks" in short.summary() and "29 ticks" in short.summary()
