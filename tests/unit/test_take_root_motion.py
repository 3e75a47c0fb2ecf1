"""A take records the root travel (and the symmetric copies' motion) it shows: played back in
the session, in a saved and reopened project, and in an exported GLB, the root walks the path
it walked live; with root motion off a take is what it always was."""
from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from animesh.app.session.core import Session, pose_rows
from animesh.components.motion import Take
from animesh.scenes.loaders import load_stream, load_target
from animesh.systems.editing.log import EditLog
from animesh.systems.retarget.root_motion import root_translations, travel_at
from support.gltf_validator import errors, require_validator, validate

ARM = [f"arm0_{i}" for i in range(9)]
LEG = ["LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase"]
PAIR = ",".join(LEG) + "=" + ",".join(ARM)
_SQUID = load_target("squid")


def _record(root_motion=None, symmetry=False, ticks=150, warm=12):
    """A squid whose arm0 a walk's leg drives: ``warm`` ticks live, then ``ticks`` recorded. Returns
    the session and per recorded tick (playhead, world positions)."""
    s = Session()
    s.open_log(EditLog(load_target("squid")))
    args = {"stream": "walk"} if root_motion is None else {"stream": "walk", "root_motion": root_motion}
    for do, a in (("source", args), ("bind", {"pairs": [PAIR]})):
        r = s.execute(do, a)
        assert r["ok"], r
    if symmetry:
        r = s.execute("symmetry", {"part": "arm0_0", "phase": 0.1})
        assert r["ok"] and r["result"]["following"], r
    for _ in range(warm):
        s.step()
    assert s.execute("record_start")["ok"]
    live = []
    for _ in range(ticks):
        s.step()
        live.append((s.timeline.playhead, pose_rows(s)[0].copy()))
    r = s.execute("record_stop")
    assert r["ok"], r
    return s, np.array([p for p, _ in live]), np.array([w for _, w in live])


def _playback(s, playheads):
    """World positions of the session's character as it plays its takes from the first
    playhead, one per tick (the source released, so only the takes move it)."""
    assert s.execute("release")["ok"]
    assert s.execute("seek", {"t_timeline": float(playheads[0])})["ok"]
    out, heads = [], []
    for _ in range(len(playheads)):
        s.step()
        heads.append(s.timeline.playhead)
        out.append(pose_rows(s)[0].copy())
    np.testing.assert_allclose(heads, playheads, atol=1e-9)
    return np.array(out)


def test_a_take_replays_the_root_travel_it_recorded_in_the_session_and_after_reopening(tmp_path):
    s, heads, live = _record()
    ch = s.character
    assert ch.meta["session_root_motion"]["mode"] == "scale"  # the session's default for chains
    take = ch.takes[-1]
    assert take.root is not None and take.root.shape == (len(heads), 4)
    mantle = ch.skeleton.names.index("mantle")
    travel = live[:, mantle] - live[0, mantle]
    assert np.abs(travel[:, [0, 2]]).max() > 0.3  # the squid crosses the floor while recording
    path = tmp_path / "walk.animesh"
    assert s.execute("save", {"path": str(path)})["ok"]
    again = _playback(s, heads)
    np.testing.assert_allclose(again[:, mantle], live[:, mantle], atol=1e-6)
    s.close()
    # Reopened in a new session, with no source: the takes alone walk the same path.
    s2 = Session()
    r = s2.execute("load", {"target": str(path)})
    assert r["ok"] and r["result"]["takes"] == 1, r
    assert s2.execute("seek", {"t_timeline": float(heads[0])})["ok"]
    reopened = []
    for _ in range(len(heads)):
        s2.step()
        reopened.append(pose_rows(s2)[0].copy())
    reopened = np.array(reopened)
    np.testing.assert_allclose(reopened[:, mantle], live[:, mantle], atol=1e-6)
    # The arm tip too (rotations and travel together).
    tip = ch.skeleton.names.index(ARM[-1])
    np.testing.assert_allclose(reopened[:, tip], live[:, tip], atol=1e-3)
    s2.close()


@require_validator()
def test_an_exported_take_carries_the_root_translation_and_passes_the_validator(tmp_path):
    s, heads, live = _record(ticks=90)
    path = tmp_path / "walk.glb"
    r = s.execute("export", {"path": str(path), "fps": 30.0})
    assert r["ok"], r
    ch = s.character
    s.close()
    report = validate(path)
    assert not errors(report), errors(report)
    clip = load_stream(str(path))
    times = np.asarray(clip.times)
    got = np.asarray(clip.local_translations)[:, clip.skeleton.names.index("mantle")]
    mantle = ch.skeleton.names.index("mantle")
    np.testing.assert_allclose(got, root_translations(ch, times)[:, mantle], atol=1e-5)
    # Within the recording, the exported root is where the root was live.
    inside = (times >= heads[0]) & (times <= heads[-1])
    assert inside.sum() > 20
    live_root = np.stack([np.interp(times[inside], heads, live[:, mantle, k]) for k in range(3)], axis=1)
    np.testing.assert_allclose(got[inside], live_root, atol=2e-3)
    assert np.ptp(got[inside][:, [0, 2]], axis=0).max() > 0.1



def test_an_exported_bvh_carries_the_root_travel_the_take_recorded(tmp_path):
    s, heads, live = _record(ticks=90)
    path = tmp_path / "walk.bvh"
    r = s.execute("export", {"path": str(path), "fps": 30.0})
    assert r["ok"], r
    ch = s.character
    s.close()
    clip = load_stream(str(path))
    times = np.asarray(clip.times)
    got = np.asarray(clip.local_translations)[:, clip.skeleton.names.index("mantle")]
    mantle = ch.skeleton.names.index("mantle")
    np.testing.assert_allclose(got, root_translations(ch, times)[:, mantle], atol=1e-4)  # BVH's printed digits
    inside = (times >= heads[0]) & (times <= heads[-1])
    live_root = np.stack([np.interp(times[inside], heads, live[:, mantle, k]) for k in range(3)], axis=1)
    np.testing.assert_allclose(got[inside], live_root, atol=2e-3)
    assert np.ptp(got[inside][:, [0, 2]], axis=0).max() > 0.1


def test_root_motion_off_records_no_travel_and_the_same_rotations_bit_for_bit():
    off, heads_off, live_off = _record("off", ticks=60)
    on, heads_on, live_on = _record("scale", ticks=60)
    t_off, t_on = off.character.takes[-1], on.character.takes[-1]
    assert t_off.root is None and t_on.root is not None
    assert travel_at(off.character, heads_off) is None
    for a, b in zip(off.character.tracks, on.character.tracks):
        assert np.array_equal(a.rotations, b.rotations) and np.array_equal(a.times, b.times)
    # With root motion off nothing but rotations moves: the mantle stays where it rests.
    mantle = off.character.skeleton.names.index("mantle")
    assert np.ptp(live_off[:, mantle], axis=0).max() == 0.0
    back_off = _playback(off, heads_off)
    back_on = _playback(on, heads_on)
    # The two takes differ by the travel alone: every joint moves with the root.
    shift = back_on[:, mantle] - back_off[:, mantle]
    np.testing.assert_allclose(back_on - back_off, np.broadcast_to(shift[:, None], back_on.shape), atol=1e-9)
    off.close()
    on.close()


def test_symmetric_copies_are_recorded_and_replay_as_shown():
    # Copy k follows 0.1·k s behind: a second of walking first, so every copy has motion.
    s, heads, live = _record("off", symmetry=True, ticks=60, warm=120)
    ch = s.character
    link_copies = len(ch.takes[-1].tracks) - 1
    assert link_copies >= 1  # the bound arm and each copy that followed it
    tips = [ch.skeleton.names.index(c.target_joints[-1]) for c in ch.chains[-len(ch.takes[-1].tracks):]]
    back = _playback(s, heads)
    np.testing.assert_allclose(back[:, tips], live[:, tips], atol=1e-3)
    # The copies move (they are not left at rest).
    assert min(np.ptp(live[:, t], axis=0).max() for t in tips) > 0.01
    s.close()


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=3, max_size=30), st.floats(0, 3), st.booleans())
def test_a_takes_travel_moves_only_the_roots_and_a_muted_take_moves_nothing(values, start, muted):
    squid = _SQUID
    times = np.linspace(0.0, 2.0, 7)
    assert root_translations(squid, times) is None
    travel = np.asarray(values[: len(values) // 3 * 3]).reshape(-1, 3)
    root = np.concatenate([np.linspace(0, 1, len(travel))[:, None], travel], axis=1)
    with_root = dataclasses.replace(Take("t", [], "mantle", start, 1.0, muted=muted), root=root)
    moved = dataclasses.replace(squid, takes=[with_root])
    got = root_translations(moved, times)
    if muted:
        assert got is None
        return
    want = np.stack([np.interp(times - start, root[:, 0], root[:, k]) for k in (1, 2, 3)], axis=1)
    np.testing.assert_allclose(got[:, 0], squid.skeleton.offset[0] + want, atol=1e-12)
    # Joints that are not skeleton roots keep their offsets bit for bit.
    assert np.array_equal(got[:, 1:], np.broadcast_to(squid.skeleton.offset[1:], got[:, 1:].shape))


def test_a_released_source_or_a_muted_take_leaves_no_travel_behind():
    s = Session()
    s.open_log(EditLog(load_target("squid")))
    s.step()
    mantle = s.character.skeleton.names.index("mantle")
    rest = pose_rows(s)[0][mantle].copy()
    for do, a in (("source", {"stream": "walk"}), ("bind", {"pairs": [PAIR]})):
        assert s.execute(do, a)["ok"]
    for _ in range(120):
        s.step()
    assert np.abs(pose_rows(s)[0][mantle] - rest)[[0, 2]].max() > 0.3  # walked off live
    assert s.execute("release")["ok"]
    s.step()
    assert np.array_equal(pose_rows(s)[0][mantle], rest)  # back where it rests: no take holds travel
    s.close()
    # A take's travel goes with it when it is muted.
    s, heads, live = _record(ticks=60)
    assert s.execute("release")["ok"]
    assert s.execute("edit", {"op": "set_take", "take": s.character.takes[-1].name, "muted": True})["ok"]
    assert s.execute("seek", {"t_timeline": float(heads[-1])})["ok"]
    s.step()
    assert np.array_equal(pose_rows(s)[0][mantle], rest)
    s.close()


def test_a_split_or_trimmed_take_keeps_the_travel_of_its_frames():
    s, heads, _ = _record(ticks=120)
    assert s.execute("release")["ok"]
    ch = s.character
    name = ch.takes[-1].name
    inside = np.linspace(heads[2], heads[-3], 40)
    before = travel_at(ch, inside)
    assert s.execute("edit", {"op": "split_take", "take": name, "at": float(heads[60])})["ok"]
    split = s.character
    assert len(split.takes) == 2 and all(t.root is not None for t in split.takes)
    np.testing.assert_allclose(travel_at(split, inside), before, atol=1e-9)  # no double, no jump
    # A trimmed take plays its frames' travel where they play; past its new end it holds.
    s.execute("undo")
    assert s.execute("edit", {"op": "trim_take", "take": name, "start": float(heads[30]),
                              "end": float(heads[90])})["ok"]
    trimmed = s.character
    mid = np.linspace(heads[31], heads[89], 20)
    np.testing.assert_allclose(travel_at(trimmed, mid), travel_at(ch, mid), atol=1e-9)
    late = travel_at(trimmed, [float(heads[-1])])
    np.testing.assert_allclose(late, travel_at(ch, [float(heads[90])]), atol=1e-6)
    s.close()
