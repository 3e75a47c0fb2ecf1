"""Renaming joints and takes, splitting and trimming takes, the loop points: the edits keep what
refers to a name consistent, keep the motion where it remains, undo exactly, and survive a
project saved and opened again."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from animesh.components import quat
from animesh.components.motion import MotionTrack
from animesh.engine.errors import UserError
from animesh.scenes.project import open_project, save_project
from animesh.systems.editing.base import EditError, chain_copy
from animesh.systems.editing.log import EditLog
from animesh.systems.editing.name_ops import SEAM
from animesh.systems.editing.take_ops import AddTake
from animesh.systems.retarget.chains import pose_at
from support.characters import make_character

SETTINGS = settings(max_examples=10, deadline=None)
seeds = st.integers(0, 2**31 - 1)
FPS = 120.0


def with_take(rng, start=0.5, frames=97, name="take 1", alone=False):
    """A random character with a recorded-like take (one frame per tick) on its bound chain
    (``alone``: the take is all its motion)."""
    ch = make_character(rng)
    c = ch.chains[0]
    if alone:
        ch.chains = []
    k = len(c.target_joints)
    rot = quat.normalize(np.cumsum(rng.normal(size=(frames, 4, 4)) * 0.1, axis=0) + [0, 0, 0, 1])
    rot[:, 0] = [0, 0, 0, 1]
    track = MotionTrack(np.arange(frames) / FPS, [0, 0.25, 0.6, 1], np.eye(3), rot, ["a", "b", "c", "d"], "live")
    template = chain_copy(c, params=np.linspace(0, 1, k))
    return AddTake(name_=name, part=c.target_joints[0], start=start, duration=(frames - 1) / FPS,
                   tracks=[track], chains=[template]).apply(ch)


def _same(a, b):
    """Two characters alike in everything an edit may touch (names, chains, takes, arrays)."""
    assert a.skeleton.names == b.skeleton.names
    assert np.array_equal(a.skeleton.offset, b.skeleton.offset) and np.array_equal(a.modeling, b.modeling)
    assert [c.target_joints for c in a.chains] == [c.target_joints for c in b.chains]
    assert [(c.track, c.time_offset, c.layer) for c in a.chains] == \
        [(c.track, c.time_offset, c.layer) for c in b.chains]
    assert a.takes == b.takes
    assert a.default_binds == b.default_binds
    assert a.bindings.tobytes() == b.bindings.tobytes()


@SETTINGS
@given(seeds, st.integers(0, 100), st.text("abcxyz _-", min_size=1, max_size=8))
def test_rename_then_undo_restores_the_character_exactly(seed, pick, word):
    rng = np.random.default_rng(seed)
    ch = with_take(rng)
    ch.default_binds = [(["A", "B"], list(ch.chains[0].target_joints))]
    old = ch.skeleton.names[pick % ch.skeleton.joint_count]
    new = "n " + word.strip() + "!" if word.strip() else "renamed"
    log = EditLog(ch)
    after = log.apply({"op": "rename", "from": old, "to": new})
    # everything that named the joint names the new one; the motion is the same
    assert old not in after.skeleton.names and after.skeleton.names.count(new) == 1
    assert all(old not in c.target_joints for c in after.chains)
    assert all(t.part != old for t in after.takes) and all(old not in t for _, t in after.default_binds)
    assert [c.target_joints for c in after.chains] == [[new if n == old else n for n in c.target_joints]
                                                      for c in ch.chains]
    assert [t.part for t in after.takes] == [new if t.part == old else t.part for t in ch.takes]
    for t in (0.0, 0.7, 1.3):
        p0, p1 = pose_at(ch, t), pose_at(after, t)
        assert np.array_equal(p0[0], p1[0]) and np.array_equal(p0[1], p1[1])
    _same(log.undo(), ch)
    # undone by replaying from the base too (an op read from a file keeps no inverse)
    log.redo()
    replayed = EditLog.from_json(ch, log.to_json())
    replayed.undo()
    _same(replayed.current, ch)
    # and renaming back gives the character it was
    _same(log.apply({"op": "rename", "from": new, "to": old}), ch)


def test_rename_refuses_a_taken_or_bad_name_and_a_missing_joint():
    ch = with_take(np.random.default_rng(1))
    log = EditLog(ch)
    a, b = ch.skeleton.names[:2]
    for op, msg in (({"op": "rename", "from": a, "to": b}, "taken"),
                    ({"op": "rename", "from": "nope", "to": "x"}, "no joint"),
                    ({"op": "rename", "from": a, "to": "a,b"}, "without"),
                    ({"op": "rename", "from": a, "to": " "}, "non-empty"),
                    ({"op": "rename_take", "take": "take 1", "to": ""}, "non-empty"),
                    ({"op": "rename_take", "take": "take 9", "to": "x"}, "no take")):
        with pytest.raises(EditError, match=msg):
            log.apply(op)
    assert log.cursor == 0 and log.current is ch


def test_renamed_project_reopens_with_the_new_names(tmp_path):
    ch = with_take(np.random.default_rng(2))
    root = ch.chains[0].target_joints[0]
    log = EditLog(ch)
    log.apply({"op": "rename", "from": root, "to": "mantle"})
    log.apply({"op": "rename_take", "take": "take 1", "to": "wave"})
    path = tmp_path / "renamed.animesh"
    save_project(path, log.current, log)
    back, back_log = open_project(path)
    assert "mantle" in back.skeleton.names and root not in back.skeleton.names
    assert [t.name for t in back.takes] == ["wave"] and back.takes[0].part == "mantle"
    assert all(c.target_joints[0] == "mantle" for c in back.chains if c.target_joints[0] in ("mantle", root))
    np.testing.assert_array_equal(pose_at(back, 0.9)[1], pose_at(log.current, 0.9)[1])
    assert [op.name for op in back_log.ops] == ["rename", "rename_take"]
    back_log.undo()
    back_log.undo()
    assert root in back_log.current.skeleton.names and back_log.current.takes[0].name == "take 1"


def _frame_times(ch, take):
    t = ch.takes[[x.name for x in ch.takes].index(take)]
    return ch.take_start(t) + ch.tracks[t.tracks[0]].times


@SETTINGS
@given(seeds, st.integers(1, 95))
def test_split_keeps_the_motion_and_each_half_drives_nothing_outside_its_span(seed, frame):
    rng = np.random.default_rng(seed)
    ch = with_take(rng, start=0.5)
    at = 0.5 + frame / FPS
    log = EditLog(ch)
    split = log.apply({"op": "split_take", "take": "take 1", "at": at})
    first, second = split.takes
    assert first.name == "take 1" and second.name == "take 1 (2)"
    assert split.take_start(first) == pytest.approx(0.5) and split.take_start(second) == pytest.approx(at)
    assert first.duration + second.duration == pytest.approx(ch.takes[0].duration)
    # the character moves as before at every frame of the take, and before and after it
    times = np.concatenate([[0.0, 0.3], _frame_times(ch, "take 1"), [2.0, 3.5]])
    p0, r0 = pose_at(ch, times)
    p1, r1 = pose_at(split, times)
    np.testing.assert_allclose(p1, p0, atol=1e-9)
    np.testing.assert_allclose(np.abs(np.einsum("tjk,tjk->tj", r0, r1)), 1.0, atol=1e-9)
    # within the cut frame's interval the second half runs at most SEAM late
    mid = at + 0.5 / FPS
    late = np.abs(pose_at(split, mid)[0] - pose_at(ch, mid)[0]).max()
    assert late <= 1.5 * np.abs(pose_at(ch, mid)[0] - pose_at(ch, mid - SEAM)[0]).max() + 1e-9
    # the first half's track samples the original's frames up to the cut; the second's after it
    a, b = split.tracks[first.tracks[0]], split.tracks[second.tracks[0]]
    orig = ch.tracks[ch.takes[0].tracks[0]]
    np.testing.assert_array_equal(a.rotations[:-1], orig.rotations[:frame + 1])
    np.testing.assert_array_equal(b.rotations[1:], orig.rotations[frame:])
    assert np.allclose(a.rotations[-1][..., 3], 1.0) and np.allclose(b.rotations[0][..., 3], 1.0)
    assert b.times[1] == pytest.approx(SEAM)
    _same(log.undo(), ch)


def test_split_first_half_drives_nothing_after_the_cut():
    ch = with_take(np.random.default_rng(5), start=0.0)
    log = EditLog(ch)
    log.apply({"op": "split_take", "take": "take 1", "at": 0.4})
    # the second half muted: after the cut the part moves as with neither half playing
    second_muted = log.apply({"op": "set_take", "take": "take 1 (2)", "muted": True})
    both_muted = log.apply({"op": "set_take", "take": "take 1", "muted": True})
    for t in (0.5, 0.7, 2.0):
        np.testing.assert_allclose(pose_at(second_muted, t)[0], pose_at(both_muted, t)[0], atol=1e-12)
    assert np.abs(pose_at(second_muted, 0.2)[0] - pose_at(both_muted, 0.2)[0]).max() > 1e-3


def test_a_trimmed_half_of_a_split_still_drives_nothing_outside_its_span():
    ch = with_take(np.random.default_rng(8), start=0.0)
    log = EditLog(ch)
    log.apply({"op": "split_take", "take": "take 1", "at": 0.4})
    log.apply({"op": "trim_take", "take": "take 1", "end": 0.3})
    trimmed = log.apply({"op": "trim_take", "take": "take 1 (2)", "start": 0.5})
    neither = log.apply({"op": "set_take", "take": "take 1", "muted": True})
    neither = log.apply({"op": "set_take", "take": "take 1 (2)", "muted": True})
    # between the trimmed ends (0.3 .. 0.5 s) neither half moves the part; inside each, the original
    for t in (0.32, 0.4, 0.48):
        np.testing.assert_allclose(pose_at(trimmed, t)[0], pose_at(neither, t)[0], atol=1e-12)
    for t in (0.1, 0.25, 0.6, 0.75):
        np.testing.assert_allclose(pose_at(trimmed, t)[0], pose_at(ch, t)[0], atol=1e-6)


def test_split_refuses_a_time_outside_the_take():
    ch = with_take(np.random.default_rng(3), start=1.0)
    for at in (0.5, 1.0, 1.0 + 96 / FPS, 3.0):
        with pytest.raises(EditError, match="not inside"):
            EditLog(ch).apply({"op": "split_take", "take": "take 1", "at": at})


@SETTINGS
@given(seeds, st.integers(0, 40), st.integers(50, 96))
def test_trim_keeps_the_motion_between_its_ends(seed, fa, fb):
    rng = np.random.default_rng(seed)
    ch = with_take(rng, start=0.25, alone=True)
    a, b = 0.25 + fa / FPS, 0.25 + fb / FPS
    log = EditLog(ch)
    trimmed = log.apply({"op": "trim_take", "take": "take 1", "start": a, "end": b})
    t = trimmed.takes[0]
    assert trimmed.take_start(t) == pytest.approx(a) and t.duration == pytest.approx(b - a)
    kept = _frame_times(ch, "take 1")[fa:fb + 1]
    np.testing.assert_allclose(pose_at(trimmed, kept)[0], pose_at(ch, kept)[0], atol=1e-9)
    # before and after it holds the new first and last poses, as every take does
    np.testing.assert_allclose(pose_at(trimmed, 0.0)[0], pose_at(ch, a)[0], atol=1e-9)
    np.testing.assert_allclose(pose_at(trimmed, 9.0)[0], pose_at(ch, b)[0], atol=1e-9)
    _same(log.undo(), ch)


def test_trim_refuses_less_than_two_frames():
    ch = with_take(np.random.default_rng(4), start=0.0)
    with pytest.raises(EditError, match="less than two frames"):
        EditLog(ch).apply({"op": "trim_take", "take": "take 1", "start": 0.3, "end": 0.3})
    with pytest.raises(EditError, match="start or end"):
        EditLog(ch).apply({"op": "trim_take", "take": "take 1"})


def test_split_and_trim_and_loop_points_survive_a_project_reopened(tmp_path):
    ch = with_take(np.random.default_rng(6), start=0.0)
    log = EditLog(ch)
    log.apply({"op": "split_take", "take": "take 1", "at": 0.4})
    log.apply({"op": "trim_take", "take": "take 1 (2)", "end": 0.7})
    log.apply({"op": "set_loop", "in": 0.1, "out": 0.6})
    path = tmp_path / "cut.animesh"
    save_project(path, log.current, log)
    back, back_log = open_project(path)
    assert [(t.name, round(back.take_start(t), 6), round(t.duration, 6)) for t in back.takes] == \
        [(t.name, round(log.current.take_start(t), 6), round(t.duration, 6)) for t in log.current.takes]
    assert back.loop_points() == (0.1, 0.6)
    times = np.linspace(0, 1, 41)
    np.testing.assert_array_equal(pose_at(back, times)[0], pose_at(log.current, times)[0])
    assert EditLog.from_json(ch, back_log.to_json()).current.loop_points() == (0.1, 0.6)


def test_set_loop_checks_its_points_and_clears_them():
    ch = with_take(np.random.default_rng(7), start=0.0)
    log = EditLog(ch)
    with pytest.raises(UserError, match="after in"):
        log.apply({"op": "set_loop", "in": 0.5, "out": 0.2})
    assert log.apply({"op": "set_loop", "out": 0.5}).loop_points() == (0.0, 0.5)
    cleared = log.apply({"op": "set_loop"})
    assert cleared.loop_points() == (0.0, cleared.timeline_end())
