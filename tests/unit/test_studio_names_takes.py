"""The studio's renames, take splits and trims and loop points without its window: each is one
edit the session logs (so the session replays it headless), one Ctrl+Z undoes it, the
selection follows a rename, and the loop plays between its points."""
from __future__ import annotations

import numpy as np
import pytest

from animesh.app.studio.controller import Studio
from animesh.scenes.project import open_project, save_project
from animesh.systems.editing.log import EditLog
from animesh.systems.retarget.chains import pose_at
from support.studio_replay import replay_log

T0 = ",".join(f"tentacle0_{k}" for k in range(12))


@pytest.fixture()
def squid_file(small_squid, tmp_path):
    path = tmp_path / "squid.animesh"
    save_project(str(path), small_squid, EditLog(small_squid))
    return str(path)


def play(st: Studio, seconds: float, t: float, fps: float = 30.0) -> tuple[float, list[float]]:
    seen = []
    for _ in range(int(round(seconds * fps))):
        t += 1.0 / fps
        st.advance(t)
        seen.append(st.playhead)
    return t, seen


def recorded(tmp_path, squid_file, seconds=2.0):
    st = Studio(str(tmp_path / "o"), autosave=False)
    st.open(squid_file)
    st.connect_stream("walk")
    st.advance(0.0)
    st.command("bind", {"pairs": [f"LeftArm,LeftForeArm,LeftHand={T0}"]})
    st.count_in_seconds = 0
    st.record()
    t, _ = play(st, seconds, 0.0)
    st.record()
    return st, t


def test_rename_split_trim_and_loop_points_undo_each_and_replay_headless(tmp_path, squid_file):
    st, t = recorded(tmp_path, squid_file)
    assert [ln.name for ln in st.lanes()] == ["take 1"]
    st.selected_joint = "tentacle0_0"
    st.hidden = {"tentacle0_0"}
    e = st.rename_joint("tentacle0_0", "left arm")
    assert e["ok"]
    # a live chain is bound by joint names: one through the renamed joint ends, and says so
    assert e["result"]["live_chains_dropped"][0].startswith("tentacle0_0..")
    assert st.selected_joint == "left arm" and st.hidden == {"left arm"}
    ch = st.character
    assert "left arm" in ch.skeleton.names and ch.takes[0].part == "left arm"
    assert all("tentacle0_0" not in c.target_joints for c in ch.chains)
    st.selected_take = "take 1"
    assert st.rename_take("take 1", "wave")["ok"] and st.selected_take == "wave"
    assert st.message == "rename take 1 to wave: done (%d joints, 1 take)" % ch.skeleton.joint_count
    st.command("release")
    st.command("pause")
    before = st.character
    st.seek(1.0)
    e = st.split_take()
    assert e["ok"], e
    a, b = st.lanes()
    assert (a.name, b.name) == ("wave", "wave (2)") and st.selected_take == "wave (2)"
    assert b.start == pytest.approx(1.0, abs=1e-6)
    assert a.duration + b.duration == pytest.approx(before.takes[0].duration)
    times = np.arange(0, 2.0, 1 / 120)
    np.testing.assert_allclose(pose_at(st.character, times)[0], pose_at(before, times)[0], atol=1e-6)
    assert st.trim_take("wave (2)", end=1.5)["ok"]
    assert st.lanes()[1].duration == pytest.approx(0.5, abs=1 / 120)
    st.seek(0.25)
    assert st.set_loop(start=st.playhead)["ok"]
    st.seek(1.25)
    assert st.set_loop(end=st.playhead)["ok"]
    assert st.loop_points() == (0.25, 1.25)
    assert [lab for lab, _ in st.history()][-6:] == [
        "rename tentacle0_0 to left arm", "rename take 1 to wave", "split wave at 1.00 s", "trim wave (2) to 1.50 s",
        "loop in 0.25 s", "loop in 0.25 s out 1.25 s"]
    # the loop plays between its points
    st.seek(0.5)
    st.loop_toggle()
    st.command("play")
    t, seen = play(st, 3.0, t)
    # (never past the out point, even read between two ticks: the next one wraps)
    assert max(seen) <= 1.25 + 1e-6 and min(seen[10:]) >= 0.25 - 1e-9 and min(seen[10:]) < 0.25 + 2 / 30
    # the session log replays headless to the same takes and names
    session, _ = replay_log(st.session.entries, tmp_path / "replay")
    assert [t.name for t in session.character.takes] == ["wave", "wave (2)"]
    assert session.character.skeleton.names == st.character.skeleton.names
    assert session.character.loop_points() == (0.25, 1.25)
    # each undoes on its own, back to the take as it was recorded
    for label in ("loop in 0.25 s out 1.25 s", "loop in 0.25 s", "trim wave (2) to 1.50 s", "split wave at 1.00 s",
                  "rename take 1 to wave", "rename tentacle0_0 to left arm"):
        st.undo()
        assert st.message == f"undid {label}"
    assert [t.name for t in st.character.takes] == ["take 1"] and "tentacle0_0" in st.character.skeleton.names
    assert st.selected_joint is None or st.selected_joint in st.character.skeleton.names


def test_a_renamed_project_saved_reopens_with_the_new_names(tmp_path, squid_file):
    st, _ = recorded(tmp_path, squid_file, seconds=0.5)
    st.rename_joint("mantle", "body")
    st.rename_take("take 1", "wave")
    path = str(tmp_path / "renamed.animesh")
    assert st.save(path)["ok"]
    ch, log = open_project(path)
    assert "body" in ch.skeleton.names and "mantle" not in ch.skeleton.names
    assert [t.name for t in ch.takes] == ["wave"]
    st2 = Studio(str(tmp_path / "o2"), autosave=False)
    assert st2.open(path)["ok"]
    assert [ln.name for ln in st2.lanes()] == ["wave"] and "body" in st2.character.skeleton.names
    assert [lab for lab, _ in st2.history()][-2:] == ["rename mantle to body", "rename take 1 to wave"]


def test_split_without_a_take_under_the_playhead_says_what_to_do(tmp_path, squid_file):
    st = Studio(str(tmp_path / "o"), autosave=False)
    st.open(squid_file)
    assert st.split_take() is None and "select a take" in st.message and not st.message_ok
