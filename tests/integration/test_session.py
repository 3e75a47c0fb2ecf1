"""One running World, interleaved: perform, record takes, edit and perform again
without stopping; nothing recorded is lost, undo restores, the same script gives the same
project, and a saved session replays to the session's own poses."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from animesh.app.session.core import Session, pose_rows
from animesh.app.session.runner import run_commands
from animesh.app.session.script import parse_script
from animesh.scenes.project import open_project
from animesh.systems.editing.log import EditLog
from animesh.systems.retarget.chains import animation_at, pose_at
from animesh.systems.retarget.root_motion import shift_positions

T0 = [f"tentacle0_{k}" for k in range(12)]
ARM2 = [f"arm2_{k}" for k in range(9)]
LEFT = "LeftArm,LeftForeArm,LeftHand"
RIGHT = "RightArm,RightForeArm,RightHand"


def same_rotations(a, b, tol):
    d = np.minimum(np.abs(a - b).max(axis=-1), np.abs(a + b).max(axis=-1))
    assert d.max() <= tol, d.max()


def two_pass_script():
    """Take 1 on the left tentacle, then a second pass on arm 2 over the same span."""
    return [{"t": 0.0, "do": "source", "stream": "walk"},
            {"t": 0.0, "do": "bind", "pairs": [f"{LEFT}={','.join(T0)}"]},
            {"t": 0.1, "do": "record_start"}, {"t": 1.5, "do": "record_stop"},
            {"t": 1.6, "do": "bind", "pairs": [f"{RIGHT}={','.join(ARM2)}"]},
            {"t": 1.7, "do": "seek", "t_timeline": 0.2},
            {"t": 1.75, "do": "record_start"}, {"t": 3.0, "do": "record_stop"}]


def run(character, script, on_tick=None) -> Session:
    s = Session()
    s.open_log(EditLog(character))
    run_commands(s, parse_script(script), on_tick=on_tick)
    bad = [e for e in s.entries if not e["ok"]]
    assert not bad, bad
    return s


@pytest.fixture(scope="module")
def two_takes(_squid_cached):
    """A session that recorded both passes, with (tick, playhead, positions, rotations) of
    every tick of the second pass."""
    import copy
    seen = []

    def watch(s):
        if s.recording and len(s.character.takes) == 1:
            seen.append((s.next_tick - 1, s.timeline.playhead, *pose_rows(s)))
    s = run(copy.deepcopy(_squid_cached), two_pass_script(), watch)
    return s, seen


def test_take_one_plays_on_part_a_while_take_two_is_recorded_on_part_b(two_takes):
    s, seen = two_takes
    names = s.character.skeleton.names
    assert [t.part for t in s.character.takes] == ["tentacle0_0", "arm2_0"]
    tip = np.array([p[names.index("tentacle0_11")] for _, _, p, _ in seen])
    arm = np.array([p[names.index("arm2_8")] for _, _, p, _ in seen])
    assert np.ptp(tip, axis=0).max() > 0.02   # take 1 drives the left tentacle
    assert np.ptp(arm, axis=0).max() > 0.02   # the performer drives arm 2 live
    assert s.link.targets == [ARM2]           # and only arm 2 is live


def test_the_saved_project_replays_both_takes_as_the_session_showed_them(two_takes, tmp_path, run_cli):
    s, seen = two_takes
    path = tmp_path / "two.animesh"
    assert s.execute("save", {"path": str(path)})["ok"]
    ch, log = open_project(path)
    assert [t.name for t in ch.takes] == ["take 1", "take 2"] and log.cursor == 2
    playheads = np.array([p for _, p, _, _ in seen])
    pos, rot = pose_at(ch, playheads)
    pos = shift_positions(ch, playheads, pos)  # the travel of the root the takes recorded
    # The take keeps each tick's chain rotations sampled in time between the stream's frames;
    # the live path slerps along the chain first, then in time: equal to second order in the
    # step between frames (here 4e-9 m, 1.3e-8 in a quaternion component).
    np.testing.assert_allclose(pos, np.array([p for *_, p, _ in seen]), atol=1e-8)
    same_rotations(rot, np.array([r for *_, r in seen]), 1e-7)
    # `animesh pose` of the project at some of those playhead times agrees too.
    pick = playheads[[3, 40, 100]]
    rc, out, err = run_cli("pose", str(path), "--times", ",".join(repr(float(x)) for x in pick), "--json")
    assert rc == 0, err
    got = np.array(json.loads(out)["positions"])
    np.testing.assert_allclose(got, np.array([seen[i][2] for i in (3, 40, 100)]), atol=1e-8)


def test_a_take_recorded_before_a_cut_drives_both_halves_and_a_merged_part_keeps_it(small_squid):
    s = run(small_squid, two_pass_script()[:4])
    before = s.character
    ts = np.linspace(0.1, 1.5, 15)
    anim_before = animation_at(before, ts)
    pos_b, rot_b = pose_at(before, 1.0)
    assert s.execute("edit", {"op": "cut", "bone": "tentacle0_6", "at": 0.5, "time": 1.0})["ok"]
    cut = s.character
    assert len(cut.shapes()) == 2
    names = cut.skeleton.names
    # At the cut's time every bone keeps its world orientation (paper §6)...
    _, rot_c = pose_at(cut, 1.0)
    for n in T0:
        same_rotations(rot_c[names.index(n)], rot_b[before.skeleton.names.index(n)], 1e-9)
    # ...and at every time each half is driven by the take: the joints on both sides of the cut
    # keep their motion (their animation rotations), and the cut-off half moves.
    anim_cut = animation_at(cut, ts)
    for n in T0:
        if n in ("tentacle0_5",):
            continue  # the bone that was cut: its rotation is split between the two new bones
        same_rotations(anim_cut[:, names.index(n)], anim_before[:, before.skeleton.names.index(n)], 1e-9)
    tip = pose_at(cut, ts)[0][:, names.index("tentacle0_11")]
    assert np.ptp(tip, axis=0).max() > 0.02
    # The running World holds the cut character: its next tick poses what pose_at says.
    s.execute("seek", {"t_timeline": 0.7})
    s.step()
    pos_w, _ = pose_rows(s)
    np.testing.assert_allclose(pos_w, shift_positions(cut, [0.7], pose_at(cut, 0.7)[0][None])[0], atol=1e-9)
    # Merge the cut-off half onto the mantle's tip: it keeps its take.
    assert s.execute("edit", {"op": "merge", "part": "tentacle0_6_root", "onto": "mantle_tip", "time": 1.0})["ok"]
    merged = s.character
    mn = merged.skeleton.names
    anim_m = animation_at(merged, ts)
    for n in T0[7:]:
        same_rotations(anim_m[:, mn.index(n)], anim_before[:, before.skeleton.names.index(n)], 1e-9)


EDITS = st.sampled_from([
    {"op": "cut", "bone": "tentacle0_5", "at": 0.4, "time": 0.5},
    {"op": "insert_node", "bone": "tentacle0_3", "at": 0.5},
    {"op": "copy", "part": "tentacle0_6", "as": "c_"},
    {"op": "time_shift", "part": "tentacle0_0", "seconds": 0.3},
    {"op": "pose", "bone": "arm2_3", "quat": [0.0, 0.0, 0.3826834, 0.9238795]},
    {"op": "merge", "part": "fin_l", "onto": "arm2_4", "time": 0.8},
    {"op": "delete", "part": "arm0_4"},
    {"op": "cut", "bone": "no_such_bone", "at": 0.5, "time": 0.0},
    {"op": "set_take", "take": "take 2", "muted": True},
])


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ops=st.lists(EDITS, min_size=1, max_size=4))
def test_undo_of_any_edit_restores_every_takes_poses_bit_for_bit(two_takes, ops):
    s0, _ = two_takes
    s = Session()
    s.open_log(EditLog(s0.character))
    ts = np.linspace(0.0, 3.0, 13)
    snaps = [pose_at(s.character, ts)]
    applied = 0
    for op in ops:
        entry = s.execute("edit", op)
        if entry["ok"]:
            applied += 1
            snaps.append(pose_at(s.character, ts))
        else:
            assert entry["error"] and "\n" not in entry["error"]
    for k in range(applied, 0, -1):
        assert s.execute("undo", {})["ok"]
        pos, rot = pose_at(s.character, ts)
        assert np.array_equal(pos, snaps[k - 1][0]) and np.array_equal(rot, snaps[k - 1][1])
        # The World holds what undo gave back.
        joints = s.world.table("joints")
        assert np.array_equal(joints.columns["modeling"][joints.rows(s.ce)], s.character.modeling)
    assert not s.execute("undo", {})["ok"]


def test_commands_that_cannot_apply_are_logged_and_the_session_goes_on(small_squid):
    s = Session()
    s.open_log(EditLog(small_squid))
    script = [{"t": 0.0, "do": "select", "candidate": 0},
              {"t": 0.0, "do": "source", "stream": "walk"},
              {"t": 0.05, "do": "edit", "op": "cut", "bone": "no_such_bone", "at": 0.5, "time": 0.0},
              {"t": 0.1, "do": "record_start"},
              {"t": 0.15, "do": "bind", "pairs": ["LeftArm,Nope=arm0_0,arm0_1"]},
              {"t": 0.2, "do": "bind", "pairs": [f"{LEFT}={','.join(T0)}"]},
              {"t": 0.3, "do": "record_start"}, {"t": 0.35, "do": "undo"}, {"t": 0.6, "do": "record_stop"}]
    run_commands(s, parse_script(script))
    errors = {e["do"]: e["error"] for e in s.entries if not e["ok"]}
    assert set(errors) == {"select", "edit", "record_start", "bind", "undo"}
    assert "matching is not on" in errors["select"] and "no_such_bone" in errors["edit"]
    assert "stop recording first" in errors["undo"] and "Nope" in errors["bind"]
    assert all("\n" not in m for m in errors.values())
    assert len(s.character.takes) == 1  # the good commands all ran


@pytest.mark.parametrize("script, message", [
    ("{}", "a session script is a JSON list"),
    ('[{"t": 0, "do": "load", "target": "squid"}, {"t": -1, "do": "play"}]', "entry 1"),
    ('[{"t": 0, "do": "fly"}]', "unknown command 'fly'"),
    ('[{"t": 1, "do": "play"}, {"t": 0.5, "do": "pause"}]', "comes before the entry above it"),
    ('[{"t": 0, "do": "seek"}]', "seek needs 't_timeline'"),
    ('[{"t": 0, "do": "loop", "on": "yes"}]', "loop on must be true or false"),
    ('[{"t": "soon", "do": "play"}]', '"t" must be a finite number'),
    ('[{"t": 0, "do": "source", "stream": "walk", "device": "leap"}]', "exactly one of"),
])
def test_a_malformed_script_is_refused_before_anything_runs(tmp_path, run_cli, script, message):
    p = tmp_path / "bad.json"
    p.write_text(script)
    out = tmp_path / "out"
    rc, stdout, err = run_cli("session", "--script", str(p), "--out", str(out))
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (out / "session.animesh").exists()


FIGURE1 = [{"t": 0.0, "do": "load", "target": "squid"},
           {"t": 0.0, "do": "source", "stream": "walk"},
           {"t": 0.0, "do": "bind", "pairs": [f"{LEFT}={','.join(T0)}"]},
           {"t": 0.1, "do": "record_start"}, {"t": 1.2, "do": "record_stop"},
           {"t": 1.3, "do": "edit", "op": "copy", "part": "tentacle0_6", "as": "copy_"},
           {"t": 1.4, "do": "edit", "op": "merge", "part": "copy_tentacle0_6", "onto": "mantle_1", "time": 0.5},
           {"t": 1.5, "do": "bind", "pairs": [f"{RIGHT}={','.join(ARM2)}"]},
           {"t": 1.55, "do": "seek", "t_timeline": 0.1},
           {"t": 1.6, "do": "record_start"}, {"t": 2.7, "do": "record_stop"},
           {"t": 2.8, "do": "release"}, {"t": 2.8, "do": "seek", "t_timeline": 0.0},
           {"t": 4.0, "do": "end"}]


@pytest.mark.slow
def test_the_same_script_gives_the_same_project_and_replay_equals_the_session(tmp_path, run_cli):
    script = tmp_path / "fig1.json"
    script.write_text(json.dumps(FIGURE1))
    runs = []
    for name in ("a", "b"):
        rc, out, err = run_cli("session", "--script", str(script), "--out", str(tmp_path / name), "--no-autosave",
                               timeout=300)
        assert rc == 0, err
        runs.append(json.loads(out.strip().splitlines()[-1]))
    a, b = runs
    assert a["errors"] == 0 and a["poses_sha256"] == b["poses_sha256"]
    assert (tmp_path / "a" / "session.animesh").read_bytes() == (tmp_path / "b" / "session.animesh").read_bytes()
    assert [t["name"] for t in a["takes"]] == ["take 1", "take 2"]
    # The last 1.2 s of the session only played the takes back from 0: `animesh replay` of the
    # project gives the same poses at the same timeline times.
    rc, out, err = run_cli("replay", "--target", str(tmp_path / "a" / "session.animesh"), "--out",
                           str(tmp_path / "replay.npz"), "--json", timeout=300)
    assert rc == 0, err
    replay = np.load(tmp_path / "replay.npz")
    ch, _ = open_project(tmp_path / "a" / "session.animesh")
    s = Session()
    s.open_log(EditLog(ch))
    seen = []
    run_commands(s, parse_script([{"t": 0.0, "do": "seek", "t_timeline": 0.0}, {"t": 1.0, "do": "end"}]),
                 on_tick=lambda s: seen.append((s.timeline.playhead, *pose_rows(s))))
    idx = [int(round(p / s.dt)) for p, _, _ in seen]
    np.testing.assert_allclose(np.array([q for _, q, _ in seen]), replay["world_positions"][idx], atol=1e-12)


def test_session_project_carries_the_edit_log_for_undo_after_reopening(two_takes, tmp_path):
    s, _ = two_takes
    path = tmp_path / "reopen.animesh"
    s.execute("save", {"path": str(path)})
    ch, log = open_project(path)
    s2 = Session()
    s2.open_log(log)
    assert s2.execute("undo", {})["ok"] and len(s2.character.takes) == 1
    assert s2.execute("redo", {})["ok"] and len(s2.character.takes) == 2
    np.testing.assert_array_equal(pose_at(s2.character, 0.5)[0], pose_at(ch, 0.5)[0])
    assert os.path.getsize(path) > 0


def test_sigkill_during_a_take_loses_at_most_a_second_and_recover_reopens_it(tmp_path):
    import signal
    import subprocess
    import sys
    import time
    script = tmp_path / "live.json"
    script.write_text(json.dumps([{"t": 0.0, "do": "load", "target": "squid"},
                                  {"t": 0.0, "do": "source", "stream": "walk", "loop": True},
                                  {"t": 0.0, "do": "bind", "pairs": [f"{LEFT}={','.join(T0)}"]},
                                  {"t": 0.2, "do": "record_start"}, {"t": 60.0, "do": "record_stop"}]))
    out = tmp_path / "live"
    env = {k: v for k, v in os.environ.items() if k != "ANIMESH_DEBUG"}
    proc = subprocess.Popen([sys.executable, "-m", "animesh.app.cli", "session", "--script", str(script),
                             "--out", str(out), "--realtime"], stderr=subprocess.PIPE, text=True, env=env)
    try:
        while True:
            line = proc.stderr.readline()
            assert line, "the session ended before recording"
            if "record_start: ok" in line:
                started = time.monotonic()
                break
        time.sleep(3.2)
        recorded = time.monotonic() - started
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (out / "session.animesh").exists()  # it never got to its own save
    r = subprocess.run([sys.executable, "-m", "animesh.app.cli", "session", "--recover", str(out)],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["recovered"]["takes"] == ["take 1 (recovered)"]
    ch, _ = open_project(out / "session.animesh")
    # Autosaves come every second while recording: at most a second (and a little scheduling
    # slack on a busy machine) of the take is lost.
    assert ch.takes[0].duration >= recorded - 1.0 - 0.5, (ch.takes[0].duration, recorded)
    assert ch.takes[0].part == "tentacle0_0"


def test_realtime_runs_every_command_at_its_tick_and_gives_the_scripted_poses(_squid_cached):
    """``--realtime`` paces frames by the wall clock through the session's pacing policy; a
    recorded stream is sampled by session time, so the ticks, each command's tick and every
    pose are the scripted run's (an ``end`` that falls inside a frame ends it there)."""
    import copy
    script = [{"t": 0.0, "do": "source", "stream": "walk"},
              {"t": 0.0, "do": "bind", "pairs": [f"{LEFT}={','.join(T0)}"]},
              {"t": 0.1, "do": "record_start"}, {"t": 0.6, "do": "record_stop"},
              {"t": 0.65, "do": "bind", "pairs": [f"{RIGHT}={','.join(ARM2)}"]},
              {"t": 0.9, "do": "end"}]
    scripted = run(copy.deepcopy(_squid_cached), script)
    live = Session()
    live.open_log(EditLog(copy.deepcopy(_squid_cached)))
    ticks = run_commands(live, parse_script(script), realtime=True)
    assert ticks == scripted.next_tick == round(0.9 / live.dt)
    assert [(e["tick"], e["do"], e["ok"]) for e in live.entries] == [
        (e["tick"], e["do"], e["ok"]) for e in scripted.entries]
    assert live.poses_sha256() == scripted.poses_sha256()
    live.close()
    scripted.close()
