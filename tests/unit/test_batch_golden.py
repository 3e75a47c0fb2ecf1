"""The batch's golden file: every tick of every joint kept (an npz beside the JSON) and compared,
positions by distance and rotations by angle, with a tolerance relative to the target's size."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from animesh.app.batch.report import (GoldenCheck, GoldenWriter, check_golden, golden_arrays_path, read_golden,
                                      within)
from animesh.app.replay import poses_digest
from animesh.components import quat
from animesh.engine.errors import FormatError, UserError

NAMES = ["hips", "thigh", "shin", "foot"]


def _poses(rng, ticks=40, joints=4) -> dict:
    q = rng.normal(size=(ticks, joints, 4))
    return {"world_positions": rng.normal(size=(ticks, joints, 3)),
            "world_rotations": q / np.linalg.norm(q, axis=-1, keepdims=True)}


def _row(key, poses, size=2.0) -> dict:
    t = np.arange(len(poses["world_positions"])) / 120.0
    return {"key": key, "status": "ok", "error": None, "frames": 10, "ticks": len(t), "joint_names": NAMES,
            "target_size": size, "poses_sha256": poses_digest(t, NAMES, poses["world_positions"],
                                                              poses["world_rotations"])}


def _golden(tmp_path, entries) -> tuple:
    path = tmp_path / "golden.json"
    writer = GoldenWriter(path, {"dt": 1 / 120})
    rows = []
    for key, poses in entries:
        row = _row(key, poses)
        writer.add({"key": key}, row, poses)
        rows.append(row)
    writer.finish(rows)
    return path, read_golden(path)


def _check(path, golden, entries, tolerance):
    check = GoldenCheck(path, golden)
    rows = []
    for key, poses in entries:
        row = _row(key, poses)
        check.add({"key": key}, row, poses)
        rows.append(row)
    check.close()
    return check_golden(golden, rows, check.moves, tolerance)


def test_every_tick_is_kept_in_an_npz_beside_the_json(tmp_path):
    poses = _poses(np.random.default_rng(1))
    path, golden = _golden(tmp_path, [("squid/walk", poses)])
    assert golden_arrays_path(path).name == "golden.npz" and golden["arrays"] == "golden.npz"
    entry = golden["pairs"]["squid/walk"]
    with np.load(tmp_path / "golden.npz") as z:
        np.testing.assert_array_equal(z[f"{entry['arrays']}_positions"], poses["world_positions"])
        np.testing.assert_array_equal(z[f"{entry['arrays']}_rotations"], poses["world_rotations"])
    assert not list(tmp_path.glob(".*.tmp"))


def test_one_joint_moved_at_one_tick_is_named_with_its_tick(tmp_path):
    rng = np.random.default_rng(2)
    poses = _poses(rng)
    path, golden = _golden(tmp_path, [("squid/walk", poses)])
    moved = {k: v.copy() for k, v in poses.items()}
    moved["world_positions"][23, 2] += [0.0, 0.003, 0.004]  # 5 mm on a 2 m target: 0.25 %
    diffs, notes = _check(path, golden, [("squid/walk", moved)], tolerance=1e-4)
    assert len(diffs) == 1 and not notes
    assert "largest joint move 0.005 units (0.25 % of the target's size 2) at shin tick 23" in diffs[0], diffs
    # The same move passes a tolerance above it: 0.5 % of the size is 1 cm.
    diffs, notes = _check(path, golden, [("squid/walk", moved)], tolerance=5e-3)
    assert not diffs and len(notes) == 1 and "within --tolerance 0.005 (0.01 units" in notes[0]


def test_a_turn_that_moves_no_joint_is_caught_by_its_angle(tmp_path):
    """A leaf's rotation moves no joint position: only the angle shows it."""
    poses = _poses(np.random.default_rng(3))
    path, golden = _golden(tmp_path, [("fox/run", poses)])
    turned = {k: v.copy() for k, v in poses.items()}
    twist = quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array(math.radians(20.0)))
    turned["world_rotations"][17:26, 3] = quat.multiply(turned["world_rotations"][17:26, 3], twist)
    diffs, _ = _check(path, golden, [("fox/run", turned)], tolerance=1e-4)
    assert len(diffs) == 1 and "no joint moved; largest turn 20° at foot tick " in diffs[0], diffs
    assert 17 <= int(diffs[0].rsplit("tick ", 1)[1]) <= 25
    diffs, notes = _check(path, golden, [("fox/run", turned)], tolerance=0.5)  # 0.5 rad ≈ 28.6°
    assert not diffs and notes


@settings(max_examples=25, deadline=None)
@given(st.floats(1e-6, 1e-2), st.floats(0.1, 100.0))
def test_the_tolerance_is_a_fraction_of_the_target_size(fraction, size):
    """A move of just under fraction × size passes, just over it fails, whatever the units."""
    for scale, passes in ((0.99, True), (1.01, False)):
        move = {"move": scale * fraction * size, "turn": 0.0, "size": size}
        assert within(move, fraction) is passes
    assert within({"move": 0.0, "turn": 0.99 * fraction, "size": size}, fraction)
    assert not within({"move": 0.0, "turn": 1.01 * fraction, "size": size}, fraction)  # radians, not units
    assert not within({"move": 0.0, "turn": 0.0, "size": size}, 0.0)  # 0: bit for bit, decided by the hash


def test_a_changed_tick_count_or_a_missing_pair_is_a_difference(tmp_path):
    rng = np.random.default_rng(5)
    a, b = _poses(rng), _poses(rng)
    path, golden = _golden(tmp_path, [("squid/a", a), ("squid/b", b)])
    shorter = {k: v[:-3] for k, v in a.items()}
    diffs, _ = _check(path, golden, [("squid/a", shorter)], tolerance=0.5)
    assert "squid/a: 40 ticks, now 37" in diffs and "squid/b: in the golden file, not in this run" in diffs


def test_an_old_or_incomplete_golden_file_is_a_clear_error(tmp_path):
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"animesh_batch_golden": 1, "pairs": {}}))
    with pytest.raises(FormatError, match="write it again with --write-golden"):
        read_golden(old)
    path, _ = _golden(tmp_path, [("squid/a", _poses(np.random.default_rng(6)))])
    golden_arrays_path(path).unlink()
    with pytest.raises(UserError, match="golden.npz is missing"):
        read_golden(path)
