"""The studio without its window (app.studio.controller.Studio): each action is the session
commands it sends, ticks follow the wall clock, the count-in, the dwell and the pedal select,
one click's edits undo as one, and the session log it writes replays to the same project."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from animesh.app.studio.controller import Studio
from animesh.app.studio.take_actions import covering_roots, lanes_of
from animesh.components import quat
from animesh.scenes.project import save_project
from animesh.systems.editing.log import EditLog
from animesh.systems.retarget.chains import pose_at
from support.studio_replay import replay_log

DT = 1.0 / 120.0
T0 = ",".join(f"tentacle0_{k}" for k in range(12))
A2 = ",".join(f"arm2_{k}" for k in range(9))


@pytest.fixture()
def squid_file(small_squid, tmp_path):
    path = tmp_path / "squid.animesh"
    save_project(str(path), small_squid, EditLog(small_squid))
    return str(path)


def frames(studio: Studio, seconds: float, start: float, fps: float = 30.0) -> float:
    """Advance the studio frame by frame as a window would (wall clock ``start`` onwards)."""
    t = start
    for _ in range(int(round(seconds * fps))):
        t += 1.0 / fps
        studio.advance(t)
    return t


def streaming(tmp_path, squid_file, t: float, autosave: bool = False) -> Studio:
    """A studio with the squid open, the walk connected and its first frame at wall time ``t``."""
    st = Studio(str(tmp_path / "o"), autosave=autosave)
    st.open(squid_file)
    st.connect_stream("walk")
    st.advance(t)
    return st


def take(studio: Studio, seconds: float, start: float) -> float:
    """R, ``seconds`` of frames, R (after the studio's count-in, if any, within them): the wall
    time after it."""
    studio.record()
    t = frames(studio, seconds, start)
    studio.record()
    return t


def test_ticks_follow_the_wall_clock_whatever_the_frame_rate(tmp_path, squid_file):
    for fps in (20.0, 75.0):
        st = Studio(str(tmp_path / f"o{fps:g}"), autosave=False)
        st.open(squid_file)
        st.advance(100.0)
        frames(st, 2.0, 100.0, fps)
        assert abs(st.session.next_tick - (1 + 2.0 / DT)) <= 2
    # a stall of a second runs a quarter second of ticks at once and drops the rest
    before = st.session.next_tick
    st.advance(100.0 + 2.0 + 1.0)
    assert st.session.next_tick - before == round(0.25 / DT)
    assert st.session.loop.schedule.telemetry.counters["ticks_dropped"] >= round(0.75 / DT) - 1


def test_count_in_then_record_then_a_second_pass_and_one_lane_per_take(tmp_path, squid_file):
    t = 50.0
    st = streaming(tmp_path, squid_file, t)
    assert st.command("bind", {"pairs": [f"LeftArm,LeftForeArm,LeftHand={T0}"]})["ok"]
    st.count_in_seconds = 0.5
    assert st.record() is None and st.count_in_left == pytest.approx(0.5)
    t = frames(st, 0.4, t)
    assert not st.session.recording
    t = frames(st, 0.2, t)
    assert st.session.recording and st.count_in_left is None
    start = next(e for e in st.session.entries if e["do"] == "record_start")
    assert start["tick"] * DT == pytest.approx(0.5 + (st.session.entries[0]["tick"]) * DT, abs=2 * DT)
    t = frames(st, 1.0, t)
    assert st.record()["ok"]
    st.command("bind", {"pairs": [f"RightArm,RightForeArm,RightHand={A2}"]})
    st.count_in_seconds = 0.0
    st.seek(0.0)
    t = take(st, 0.5, t)
    lanes = st.lanes()
    assert [ln.name for ln in lanes] == ["take 1", "take 2"]
    assert lanes[0].parts == ["tentacle0_0"] and lanes[1].parts == ["arm2_0"]
    assert lanes[0].duration == pytest.approx(1.0 + 0.6 - 0.5, abs=0.03)
    assert lanes[1].start == pytest.approx(0.0, abs=1e-9)
    # the log on disk is the session's
    log = json.loads((tmp_path / "o" / "session-log.json").read_text())
    assert [e["do"] for e in log["entries"]] == [e["do"] for e in st.session.entries]


def test_solo_mute_shift_and_delete_undo_as_one_each_and_takes_come_back(tmp_path, squid_file):
    t = 10.0
    st = streaming(tmp_path, squid_file, t)
    st.command("bind", {"pairs": [f"LeftArm,LeftForeArm,LeftHand={T0}", f"RightArm,RightForeArm,RightHand={A2}"]})
    st.count_in_seconds = 0
    for _ in range(2):
        t = take(st, 0.4, t)
    assert len(st.character.takes) == 2
    st.solo("take 2")
    assert [ln.muted for ln in st.lanes()] == [True, False]
    # shifting take 1 (two chains on two arms) is one time_shift per part, undone as one
    n = len(st.session.entries)
    st.shift_take("take 1", 0.25)
    shifts = [e for e in st.session.entries[n:] if e.get("op") == "time_shift"]
    assert sorted(e["part"] for e in shifts) == ["arm2_0", "tentacle0_0"]
    assert st.lanes()[0].start == pytest.approx(st.character.takes[0].start + 0.25, abs=1e-6)
    st.undo()
    assert st.lanes()[0].start == pytest.approx(st.character.takes[0].start, abs=1e-9)
    st.undo()  # the solo
    assert [ln.muted for ln in st.lanes()] == [False, False]
    st.delete_take("take 1")
    assert [t.name for t in st.character.takes] == ["take 2"]
    st.undo()
    st.undo()  # the second take's record_stop
    assert len(st.character.takes) == 1
    st.redo()
    assert len(st.character.takes) == 2


def test_remove_take_leaves_the_others_motion_as_muting_it_would(small_squid, tmp_path, squid_file):
    t = 0.0
    st = streaming(tmp_path, squid_file, t)
    st.command("bind", {"pairs": [f"LeftArm,LeftForeArm,LeftHand={T0}"]})
    st.count_in_seconds = 0
    t = take(st, 0.5, t)
    st.command("bind", {"pairs": [f"RightArm,RightForeArm,RightHand={A2}", f"LeftArm,LeftForeArm,LeftHand={T0}"]})
    t = take(st, 0.5, t)
    both = st.character
    st.mute("take 1", True)
    times = np.linspace(0.0, 1.2, 9)
    want = pose_at(st.character, times)
    st.undo()
    st.delete_take("take 1")
    got = pose_at(st.character, times)
    np.testing.assert_allclose(got[0], want[0], atol=1e-12)
    assert len(st.character.tracks) == len(both.tracks) - 1
    st.undo()
    assert st.character is both  # undo gives back the very character, every take with it


def test_covering_roots_keep_only_the_outermost_parts(small_squid):
    sk = small_squid.skeleton
    assert set(covering_roots(sk, ["tentacle0_3", "tentacle0_0", "arm1_0"])) == {"arm1_0", "tentacle0_0"}
    assert covering_roots(sk, ["mantle", "arm1_0"]) == ["mantle"]
    assert lanes_of(small_squid) == []


def test_select_with_flip_y_binds_the_candidates_chains_flipped(tmp_path, squid_file):
    st = streaming(tmp_path, squid_file, 0.0)
    frames(st, 0.3, 0.0)
    assert st.match()["ok"] and st.candidates()
    st.flip_y = True
    e = st.select()
    assert e["do"] == "bind" and e["ok"] and e["flip_y"] is True
    assert st.session.link.flip_y
    e = st.set_flip_y(False)
    assert e["do"] == "bind" and not st.session.link.flip_y
    assert [t for t in st.session.link.targets if t]


def test_the_pedal_taps_to_cycle_and_holds_to_select(tmp_path, squid_file):
    st = streaming(tmp_path, squid_file, 0.0)
    frames(st, 0.3, 0.0)
    st.match()
    st.pedal_down(1.0)
    st.pedal_up(1.2)
    assert st.session.entries[-1]["do"] == "cycle"
    st.pedal_down(2.0)
    st.pedal_poll(2.3)
    assert st.session.entries[-1]["do"] == "cycle"
    st.pedal_poll(2.7)
    assert st.session.entries[-1]["do"] == "select" and st.session.entries[-1]["ok"]
    st.pedal_up(3.0)
    assert st.session.entries[-1]["do"] == "select"  # the release after a hold does nothing more


def test_a_pose_held_still_for_the_dwell_time_selects(tmp_path, squid_file, walk_clip):
    # A performer who holds still: the walk's frame 100 over and over.
    from animesh.devices.bvh import write_bvh
    c = walk_clip
    n = c.frame_count
    path = tmp_path / "still.bvh"
    write_bvh(str(path), c.skeleton, c.times, np.repeat(c.local_rotations[100:101], n, 0),
              np.repeat(c.local_translations[100:101], n, 0))
    st = Studio(str(tmp_path / "o"), autosave=False)
    st.open(squid_file)
    st.connect_stream(str(path))
    st.dwell_on, st.dwell_seconds = True, 1.0
    t = 0.0
    st.advance(t)
    t = frames(st, 0.2, t)
    st.match()
    t = frames(st, 0.6, t)
    assert not any(e["do"] == "select" for e in st.session.entries) and 0 < st.dwell_progress < 1
    frames(st, 0.7, t)
    sel = [e for e in st.session.entries if e["do"] == "select"]
    assert len(sel) == 1 and sel[0]["ok"]


def test_pose_by_drag_turns_the_bone_by_the_drag_rotation_in_the_world(tmp_path, squid_file):
    st = Studio(str(tmp_path / "o"), autosave=False)
    st.open(squid_file)
    st.advance(0.0)
    sk = st.character.skeleton
    b = sk.index("tentacle0_5")
    p = int(sk.parent[b])
    before, _ = pose_at(st.character, 0.0)
    turn = quat.from_axis_angle(np.array([0.0, 0.0, -1.0]), np.array(0.4))
    assert st.pose_bone("tentacle0_5", turn)["ok"]
    after, _ = pose_at(st.character, 0.0)
    d0, d1 = before[b] - before[p], after[b] - after[p]
    np.testing.assert_allclose(quat.rotate(turn, d0), d1, atol=1e-6)  # the logged quat has 7 digits
    np.testing.assert_allclose(after[p], before[p], atol=1e-12)


def test_the_session_log_replays_headless_to_the_same_project(tmp_path, squid_file, run_cli):
    t = 0.0
    st = streaming(tmp_path, squid_file, t)
    t = frames(st, 0.3, t)
    st.match()
    st.cycle(1)
    st.select()
    st.count_in_seconds = 0.25
    t = take(st, 1.0, t)
    st.cut("tentacle0_6", 0.5)
    st.merge("tentacle0_6_root", "mantle_tip")
    st.shift_take("take 1", 0.5)
    st.save(str(tmp_path / "studio.animesh"))
    frames(st, 0.2, t)
    assert all(e["ok"] for e in st.session.entries), [e for e in st.session.entries if not e["ok"]]
    log = json.loads((tmp_path / "o" / "session-log.json").read_text())
    session, moved = replay_log(log["entries"], tmp_path)
    def results(entries):  # what each command answered (a save's path is where it was sent)
        return [{k: v for k, v in e.get("result", {}).items() if k != "path"} for e in entries]
    assert results(session.entries) == results(log["entries"])
    (a, b), = moved.items()
    assert open(a, "rb").read() == open(b, "rb").read()
    # the script it writes beside the log replays with animesh session to the same project
    # (its save writes under --out, not over the studio's file), and so does the log itself
    saved = open(a, "rb").read()
    os.remove(a)
    for name in ("session-script.json", "session-log.json"):
        rc, out, err = run_cli("session", "--script", tmp_path / "o" / name, "--out", tmp_path / name,
                               "--no-autosave")
        assert rc == 0, err
        assert not os.path.exists(a)
        assert (tmp_path / name / "session.animesh").read_bytes() == saved
        assert (tmp_path / name / "studio.animesh").read_bytes() == saved
        assert json.loads(out.strip().splitlines()[-1])["written_under_out"] == {a: str(tmp_path / name / "studio.animesh")}


def test_the_edit_actions_send_their_ops_and_each_undoes(tmp_path, squid_file, data_dir):
    st = Studio(str(tmp_path / "o"), autosave=False)
    st.open(squid_file)
    st.advance(0.0)
    n0 = st.character.skeleton.joint_count
    assert st.insert_node("tentacle1_3", 0.25)["ok"] and "tentacle1_3_mid" in st.character.skeleton.names
    assert st.remove_node("tentacle1_3_mid")["ok"] and st.character.skeleton.joint_count == n0
    assert st.copy_part("arm2_0")["ok"] and len(st.character.shapes()) == 2
    root = st.character.shapes()[1][0]
    assert root.startswith("copy_")
    assert st.move_part(root, [0.3, 0.0, 0.0])["ok"]
    assert st.merge(root, "mantle_1")["ok"] and len(st.character.shapes()) == 1
    assert st.add(str(data_dir / "gltf" / "SimpleSkin.gltf"))["ok"] and len(st.character.shapes()) == 2
    for _ in range(4):
        st.undo()
    assert st.character.skeleton.joint_count == n0 and len(st.character.shapes()) == 1
    assert st.delete_part("arm2_0")["ok"] and "arm2_0" not in st.character.skeleton.names
    st.undo()
    assert "arm2_0" in st.character.skeleton.names
    # a bad edit is one line in the message, and nothing changes
    before = st.character
    e = st.cut("no_such_bone", 0.5)
    assert not e["ok"] and "no_such_bone" in st.message and "\n" not in st.message and st.character is before


def test_paste_a_take_onto_another_chain(tmp_path, squid_file):
    t = 0.0
    st = streaming(tmp_path, squid_file, t)
    st.command("bind", {"pairs": [f"LeftArm,LeftForeArm,LeftHand={T0}"]})
    st.count_in_seconds = 0
    t = take(st, 0.5, t)
    st.release()
    arm = [f"arm3_{k}" for k in range(9)]
    e = st.paste_take("take 1", arm)
    assert e["ok"], e
    assert any(c.target_joints == arm for c in st.character.chains)
    st.undo()
    assert not any(c.target_joints == arm for c in st.character.chains)


def test_a_take_being_recorded_is_autosaved_and_reopens_from_the_autosave(tmp_path, squid_file):
    import time

    from animesh.app.session.runner import AUTOSAVE_NAME
    t = time.monotonic()  # autosave runs by the wall clock the window passes to advance
    st = streaming(tmp_path, squid_file, t, autosave=True)
    st.command("bind", {"pairs": [f"LeftArm,LeftForeArm,LeftHand={T0}"]})
    st.count_in_seconds = 0
    st.record()
    st.autosave.last_save -= 10.0  # as if the last autosave was long ago: one falls due now
    t = frames(st, 0.5, t)
    st.autosave.finish()
    assert st.session.recording and st.autosave.count >= 1 and st.autosave.error is None
    again = Studio(str(tmp_path / "o2"), autosave=False)
    e = again.open(str(tmp_path / "o" / AUTOSAVE_NAME))
    assert e["ok"] and [t.name for t in again.character.takes] == ["take 1 (recovered)"]
    assert again.character.takes[0].duration > 0 and not again.dirty


def test_reconnect_sends_the_same_source_again_and_the_status_says_what_it_is(tmp_path, squid_file):
    st = Studio(str(tmp_path / "o"), autosave=False)
    assert st.reconnect() is None and not st.message_ok  # nothing to reconnect yet
    st.open(squid_file)
    assert st.source_status()["state"] == "none"
    st.connect_stream("walk")
    frames(st, 0.2, 0.0)
    s = st.source_status()
    assert s["route"] == "walk" and s["state"] == "live" and s["frames"] > 0
    e = st.reconnect()
    assert e["do"] == "source" and e["ok"] and e["stream"] == "walk"
    assert [x["do"] for x in st.session.entries].count("source") == 2


def test_the_playhead_stands_at_0_until_play_or_record_and_the_first_take_starts_at_0(tmp_path, squid_file):
    t = 40.0
    st = streaming(tmp_path, squid_file, t)
    t = frames(st, 1.0, t)
    assert st.playhead == 0.0 and not st.timeline.playing
    assert st.command("bind", {"pairs": [f"LeftArm,LeftForeArm,LeftHand={T0}"]})["ok"]
    st.count_in_seconds = 0.5
    t = take(st, 1.5, t)
    lane = st.lanes()[0]
    assert lane.start == 0.0 and lane.duration == pytest.approx(1.0, abs=0.03)
    # the project reopened: the playhead is home again
    path = str(tmp_path / "one.animesh")
    assert st.save(path)["ok"]
    t = frames(st, 0.5, t)
    assert st.playhead > 0.4
    assert st.open(path)["ok"]
    frames(st, 0.5, t)
    assert st.playhead == 0.0


def test_a_moved_take_loops_and_ends_where_it_plays_now_even_reopened(tmp_path, squid_file):
    t = 0.0
    st = streaming(tmp_path, squid_file, t)
    st.command("bind", {"pairs": [f"LeftArm,LeftForeArm,LeftHand={T0}"]})
    st.count_in_seconds = 0
    st.seek(2.0)
    t = take(st, 1.0, t)
    lane = st.lanes()[0]
    assert lane.start == pytest.approx(2.0, abs=1e-6)
    end0 = lane.start + lane.duration
    assert st.character.timeline_end() == pytest.approx(end0, abs=1e-6)
    st.shift_take("take 1", -2.0)  # dragged back to 0
    assert st.lanes()[0].start == pytest.approx(0.0, abs=1e-6)
    assert st.character.timeline_end() == pytest.approx(lane.duration, abs=1e-6)
    assert st.loop_toggle()["result"]["end"] == pytest.approx(lane.duration, abs=1e-6)
    # playing on, the loop wraps at the moved end, never reaching the old one
    st.seek(0.0)
    st.command("play")
    seen = []
    for _ in range(int(3.5 * 30)):
        t += 1 / 30
        st.advance(t)
        seen.append(st.playhead)
    assert max(seen) <= lane.duration + 2 / 30 and min(seen[30:]) < 0.2
    path = str(tmp_path / "moved.animesh")
    assert st.save(path)["ok"]
    st2 = Studio(str(tmp_path / "o2"), autosave=False)
    st2.open(path)
    assert st2.character.timeline_end() == pytest.approx(lane.duration, abs=1e-6)
    assert st2.lanes()[0].start == pytest.approx(0.0, abs=1e-6)


def test_the_history_labels_each_edit_and_undo_redo_say_what_they_did(tmp_path, squid_file):
    t = 0.0
    st = streaming(tmp_path, squid_file, t)
    st.command("bind", {"pairs": [f"LeftArm,LeftForeArm,LeftHand={T0}"]})
    st.count_in_seconds = 0
    t = take(st, 0.3, t)
    assert st.message.startswith("recorded take 1 on tentacle0_0")
    st.cut("tentacle1_6", 0.5)
    assert st.message == f"cut tentacle1_6 at 0.50: done ({st.character.skeleton.joint_count} joints, 1 take)"
    assert st.flash_roots() == ["mantle", "tentacle1_6_root"]
    st.merge("tentacle1_6_root", "mantle_tip")
    assert [lab for lab, _ in st.history()] == ["record take 1 on tentacle0_0", "cut tentacle1_6 at 0.50",
                                                "merge tentacle1_6_root onto mantle_tip"]
    st.undo()
    assert st.message == "undid merge tentacle1_6_root onto mantle_tip"
    assert [done for _, done in st.history()] == [True, True, False]
    st.redo()
    assert st.message == "redid merge tentacle1_6_root onto mantle_tip"
    st.jump_to(1)
    assert [done for _, done in st.history()] == [True, False, False] and "tentacle1_6_root" not in st.character.skeleton.names
    for _ in range(int(2 * 30)):
        t += 1 / 30
        st.advance(t)
    assert st.flash_roots() == []  # the two tints last a moment only


def test_a_copy_is_set_beside_and_selected_and_a_removed_node_is_no_longer_selected(tmp_path, squid_file):
    st = Studio(str(tmp_path / "o"), autosave=False)
    st.open(squid_file)
    st.advance(0.0)
    n = len(st.session.entries)
    st.copy_part("arm1_4")
    assert [e.get("op") for e in st.session.entries[n:]] == ["copy", "transform"]
    assert st.selected_joint == "copy_arm1_4"
    st.advance(0.1)
    jp = st.joint_positions()
    names = st.character.skeleton.names
    right = np.cross(st.view.direction, st.view.up)
    squid = [i for i, nm in enumerate(names) if not nm.startswith("copy_")]
    copy = [i for i, nm in enumerate(names) if nm.startswith("copy_")]
    assert (jp[copy] @ right).min() > (jp[squid] @ right).max()  # clear of the squid, to its right
    st.undo()
    assert "copy_arm1_4" not in st.character.skeleton.names and st.selected_joint is None
    st.copy_part("arm1_4")
    st.copy_part("arm1_4")  # a second copy gets its own names
    assert st.selected_joint == "copy2_arm1_4" and "copy_arm1_4" in st.character.skeleton.names
    st.selected_joint = "arm1_5"
    assert st.remove_node("arm1_5")["ok"]
    assert st.selected_joint is None
