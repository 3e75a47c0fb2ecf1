"""``animesh demo --matching`` (the paper's workflow): while the performer cycles, the
squid holds still and the text names the candidate; after the selection the chosen part moves
with the walk. Headless (GIF, contact sheet, telemetry), in-process (the world's joints), and in
a window under Xvfb with the script pressing the keys."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image, ImageSequence

W, H, FPS, SECONDS = 240, 180, 15.0, 3.2  # 15 fps: 8 engine ticks a frame, none dropped


@pytest.fixture(scope="module")
def headless(tmp_path_factory, run_cli):
    out = tmp_path_factory.mktemp("matching")
    rc, so, se = run_cli("demo", "--matching", "--headless", "--vertices", "4000", "--seconds", SECONDS,
                         "--fps", FPS, "--size", f"{W}x{H}", "--out", out, timeout=300)
    return out, rc, so, se


def _gif_frames(path):
    with Image.open(path) as im:
        assert im.format == "GIF" and im.size == (W, H)
        return [np.asarray(f.convert("RGB"), np.int16) for f in ImageSequence.Iterator(im)]


def _key(e):
    return (e["level"], e["root"], tuple(tuple(b) for b in e["targets"]))


def test_headless_writes_gif_sheet_and_telemetry_with_the_candidates_shown(headless):
    out, rc, so, se = headless
    assert rc == 0, se
    gif, sheet, tel = out / "matching.gif", out / "matching.png", out / "telemetry.json"
    assert str(gif) in so and str(sheet) in so and str(tel) in so
    frames = _gif_frames(gif)
    assert len(frames) >= 30
    with Image.open(sheet) as im:
        assert im.format == "PNG" and im.size[0] > 3 * W
    info = json.loads(tel.read_text())
    m = info["matching"]
    sel = m["selected"]
    assert sel is not None, so
    assert sel["t"] == pytest.approx(2.4, abs=0.11)             # the script selects at ~2.4 s
    before = [e for e in m["shown"] if e["t"] < sel["t"]]
    assert len({_key(e) for e in before}) >= 2                  # it cycled through several
    assert sum(e.get("by") == "cycle" for e in before) >= 2
    assert _key(before[-1]) == _key(sel)                        # it selected the one it showed
    # The bound chains are the selected branches (without the sub-tree root they share).
    for b, t in zip(sel["bound"], sel["targets"]):
        assert b["target"] == t[-len(b["target"]):] and len(b["target"]) >= 2
    st = m["match_ms"]
    assert st["n"] > 0 and 0 < st["p50_ms"] <= st["p99_ms"] <= st["max_ms"]
    assert m["count"] == 49                                     # the walk's legs on the squid's crown
    assert info["telemetry"]["systems"]["match"]["n"] > 0


def test_headless_squid_is_still_while_cycling_and_moves_after_the_selection(headless):
    out, rc, so, se = headless
    assert rc == 0, se
    frames = _gif_frames(out / "matching.gif")
    m = json.loads((out / "telemetry.json").read_text())["matching"]
    sel = m["selected"]["frame"]
    changes = {e["frame"] for e in m["shown"]}
    # The squid's part of the frame: right of the performer's figure, above the text box.
    region = (slice(0, int(0.75 * H)), slice(int(0.3 * W), W))
    diff = [np.abs(frames[i + 1][region] - frames[i][region]).max() for i in range(len(frames) - 1)]
    still = [diff[i] for i in range(1, sel - 1) if i + 1 not in changes]
    assert len(still) >= 10 and max(still) == 0, "the squid moved before anything was selected"
    moving = [diff[i] for i in range(sel + 1, len(frames) - 1)]
    assert len(moving) >= 5 and min(moving) > 0 and np.mean(np.array(moving) > 40) > 0.5


def _session(character, clip):
    from animesh.app.demo_matching import MatchingSession, trimmed_clip
    from animesh.devices.clip_source import ClipSource
    return MatchingSession(character, ClipSource(trimmed_clip(clip), loop=True), with_skin=False)


def test_session_binds_nothing_until_selected_then_the_tip_follows_the_walk(small_squid, walk_clip):
    s = _session(small_squid, walk_clip)
    names = small_squid.skeleton.names
    joints = s.world.table("joints")
    rows = joints.rows(s.ce)
    poses, texts = [], []
    for i in range(105):                                        # 3.5 s at 30 fps
        s.frame(0.0 if i == 0 else 1 / 30)
        poses.append(joints.columns["world_pos"][rows].copy())
        texts.append(s.text())
    poses = np.array(poses)
    sel = s.selected
    assert sel is not None and len(s.selections) == 1
    k = sel["frame"]
    # Matching only ranks: until the selection not a joint of the squid moved.
    np.testing.assert_array_equal(poses[:k + 1], np.broadcast_to(poses[0], poses[:k + 1].shape))
    assert all(t.endswith("- cycling") and t.startswith("match ") and "/49 score " in t for t in texts[:k])
    assert texts[-1].startswith("selected: ") and texts[-1].endswith("- live transfer")
    assert sel["label"] in texts[-1]
    bound = [b["target"] for b in sel["bound"]]
    for chain in bound:
        tip = poses[k + 3:, names.index(chain[-1])]
        assert np.ptp(tip, axis=0).max() > 0.05, f"{chain[-1]} does not follow the walk"
    # The rest of the squid holds still: no other branch is driven.
    moving = {names.index(n) for c in bound for n in c}
    others = [j for j in range(len(names)) if j not in moving and not any(
        names[j].startswith(c[0].rsplit("_", 1)[0] + "_") for c in bound)]
    np.testing.assert_allclose(poses[-1][others], poses[0][others], atol=1e-9)
    # What is highlighted: the selected branches on the squid, the paired source chains.
    hl = {names[j] for j in s.highlight_targets()}
    assert hl == {n for b in sel["targets"] for n in b}
    src = s.source.topology.skeleton.names
    assert {src[j] for j in s.highlight_source()} == {n for b in sel["bound"] for n in b["source"]}


def test_session_match_again_then_select_another_replaces_the_part(small_squid, walk_clip):
    s = _session(small_squid, walk_clip)
    s.script = []                                               # a performer at the keys instead
    s.frame(0.0)
    s.act("select")
    first = s.selected
    for _ in range(5):
        s.frame(1 / 30)
    s.act("next")                                               # not matching: ignored
    assert s.selected is first and "live transfer" in s.text()
    s.act("restart")
    s.frame(1 / 30)
    assert s.text().endswith("- cycling")
    for _ in range(3):
        s.act("next")
    shown = s.state.current
    s.act("select")
    assert len(s.selections) == 2 and s.selected["rank"] == shown.rank
    link = s.world.get("link", s.se)
    assert link.targets == [b["target"] for b in s.selected["bound"]]
    assert [c.target_joints for c in link.bound] == link.targets   # the old chains left with the old link
    with pytest.raises(ValueError):
        s.act("dance")


def test_helpers_name_branches_and_drop_the_t_pose(walk_clip):
    from animesh.app.demo_matching import branch_label, trimmed_clip
    assert branch_label(["mantle", "arm2_0", "arm2_8"]) == "arm2"
    assert branch_label(["a", "LeftHand"]) == "LeftHand"
    c = trimmed_clip(walk_clip)
    assert c.frame_count == walk_clip.frame_count - 1 and c.times[0] == 0.0
    np.testing.assert_array_equal(c.local_rotations[0], walk_clip.local_rotations[1])


def test_matching_with_match_is_refused_in_one_line(run_cli, tmp_path):
    rc, so, se = run_cli("demo", "--matching", "--match", "0", "--headless", "--out", tmp_path)
    assert rc == 2 and "--matching" in se and "Traceback" not in se and len(se.strip().splitlines()) == 1


@pytest.mark.gl
def test_window_keys_cycle_and_select(xvfb, tmp_path):
    env = dict(os.environ, DISPLAY=xvfb)
    env.pop("ANIMESH_HEADLESS", None)
    r = subprocess.run([sys.executable, "-m", "animesh.app.cli", "demo", "--matching", "--script", "--seconds", "3.5",
                        "--vertices", "4000", "--size", "320x240", "--out", str(tmp_path)],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("keys: N next") == 1 and "in a window" in r.stdout
    tel = json.loads((tmp_path / "telemetry.json").read_text())
    assert tel["backend"] == "window" and tel["frames_rendered"] >= 10
    m = tel["matching"]
    # The script pressed N three times and Enter through the window's key handlers.
    assert m["selected"] is not None and m["selected"]["t"] >= 2.4
    assert sum(e.get("by") == "cycle" for e in m["shown"]) >= 2
    assert not (tmp_path / "matching.gif").exists()
