"""The body frames a walk's swing is carried in (systems.retarget.body_frame)."""
from __future__ import annotations

import numpy as np
import pytest

from animesh.systems.retarget import body_frame


def _box(length_axis, n=2000, seed=0):
    """Points of a box 1.0 long along ``length_axis``, 0.3 wide, 0.4 high: symmetric."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-0.5, 0.5, (n, 3)) * [1.0, 0.4, 0.3]
    p = np.concatenate([p, p * [-1, 1, 1], p * [1, 1, -1], p * [-1, 1, -1]])
    return p if length_axis == 0 else p[:, [2, 1, 0]]


def test_the_performer_facing_the_front_camera_has_left_plus_x_forward_plus_z():
    f = body_frame.source_frame([0.0, 0.0, -1.0], [0.0, 1.0, 0.0])
    np.testing.assert_allclose(f, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("axis, turn", [(0, 0.0), (2, 0.0), (0, 0.6), (2, -1.1)])
def test_a_characters_forward_runs_along_its_length_and_agrees_with_the_performers(axis, turn):
    c, s = np.cos(turn), np.sin(turn)
    yaw = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    points = _box(axis) @ yaw.T
    src = body_frame.source_frame([0.0, 0.0, -1.0], [0.0, 1.0, 0.0])
    f = body_frame.target_frame(points, src)
    np.testing.assert_allclose(f.T @ f, np.eye(3), atol=1e-9)
    assert np.linalg.det(f) == pytest.approx(1.0)
    length = yaw @ np.eye(3)[axis]
    assert abs(f[:, 2] @ length) > 0.999                         # forward along the length
    assert f[:, 2] @ src[:, 2] >= -1e-9                          # not turned away from the performer
    np.testing.assert_allclose(f[:, 1], [0, 1, 0], atol=1e-12)


def test_a_character_sideways_on_faces_a_quarter_turn_left_of_the_performer():
    f = body_frame.target_frame(_box(0), body_frame.source_frame([0.0, 0.0, -1.0], [0.0, 1.0, 0.0]))
    np.testing.assert_allclose(f[:, 2], [1.0, 0.0, 0.0], atol=1e-9)


def test_keeps_swing_tells_a_left_right_axis_turned_away():
    eye = np.eye(3)
    assert body_frame.keeps_swing(eye, eye, eye, eye)
    quarter = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])   # a quarter turn about up
    assert not body_frame.keeps_swing(eye, quarter, eye, eye)
    assert body_frame.keeps_swing(eye, quarter, eye, quarter)


def test_an_unknown_swing_is_refused():
    from animesh.systems.retarget.chains import bind_clip_chains
    with pytest.raises(ValueError, match="swing 'sideways'"):
        bind_clip_chains(None, None, [], swing="sideways")
