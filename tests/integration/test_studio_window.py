"""``animesh studio`` in a real window under Xvfb, driven by real X input (xdotool: pointer
motion, clicks, drags, keys), checked by what the X server shows and by the session log and
project the studio writes. The studio's status file only says where things are on screen and
when something happened (so the tests wait for state, never for a fixed time)."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from animesh.benchmarks.xdrive import StudioRun, xdotool
from animesh.scenes.project import open_project
from support.gltf_validator import require_validator, validate
from support.studio_replay import replay_log
from support.studio_window import BIG_SCREEN

pytestmark = [pytest.mark.gl, pytest.mark.slow]
FOX = os.path.join(os.path.dirname(__file__), "..", "data", "gltf", "Fox.glb")
HIGHLIGHT = np.array([38, 230, 255])   # the renderer's highlight colour (systems/render/shaders.py)
LANE = np.array([120, 200, 90])        # a take's bar in the timeline (app/studio/panels.py)


def project(status: dict, points) -> np.ndarray:
    """Pixel positions in the window of world points, by a pinhole camera built here from the
    status file's eye, target, up and field of view (not by the studio's code)."""
    cam = status["camera"]
    eye, target, up = (np.asarray(cam[k], float) for k in ("eye", "target", "up"))
    f = (target - eye) / np.linalg.norm(target - eye)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    vx, vy, vw, vh = status["viewport"]
    t = math.tan(math.radians(cam["fov_deg"]) / 2)
    p = np.asarray(points, float) - eye
    z = p @ f
    x = (p @ r) / (z * t * vw / vh)
    y = (p @ u) / (z * t)
    return np.stack([vx + (x + 1) * vw / 2, vy + (1 - y) * vh / 2], axis=1)


def colour_mask(img, colour, tol=40) -> np.ndarray:
    return np.abs(img.astype(int) - colour).max(axis=2) <= tol


def segment_distance(px: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (N,) of points px (N, 2) to the nearest of segments a→b (M, 2)."""
    d = b - a
    dd = np.maximum((d * d).sum(1), 1e-9)
    t = np.clip(((px[:, None] - a[None]) * d[None]).sum(2) / dd[None], 0, 1)
    q = a[None] + t[..., None] * d[None]
    return np.linalg.norm(px[:, None] - q, axis=2).min(1)


def check_highlight(r: StudioRun) -> tuple[list[str], np.ndarray]:
    """Screenshot the candidate being shown; its highlighted pixels must sit on its bones. The
    screenshot falls between two statuses while the walk moves the bones (further apart on a
    busy machine): a pixel counts where it is on the bones as either status has them."""
    for _ in range(10):  # the shown candidate may change between a status and a screenshot
        before = r.frames_pass(2)
        img = r.screenshot()
        after = r.frames_pass(1)
        if before["highlight"] == after["highlight"] and before["camera"] == after["camera"] and after["highlight"]:
            break
    else:
        pytest.fail("the candidate shown kept changing")
    s = after
    names = s["joints"]
    hl = [names.index(n) for n in s["highlight"]]
    pts = project(s, np.asarray(s["joints_world"])[hl])
    was = project(before, np.asarray(before["joints_world"])[hl])
    vx, vy, vw, vh = (int(v) for v in s["viewport"])
    mask = colour_mask(img, HIGHLIGHT)
    view = np.zeros_like(mask)
    view[vy:vy + vh, vx:vx + vw] = True
    ys, xs = np.nonzero(mask & view)
    assert len(xs) > 20 * len(hl) * 0.5, f"only {len(xs)} highlight pixels for {len(hl)} joints"
    px_all = np.stack([xs, ys], 1).astype(float)
    # every highlighted joint has highlight pixels on it (where it was at the screenshot) ...
    for k, n in enumerate(s["highlight"]):
        near = segment_distance(px_all, was[k][None], pts[k][None]) <= 4.0
        assert near.any(), f"no highlight pixel at {n} ({pts[k][0]:.0f}, {pts[k][1]:.0f})"
    # ... and the highlight pixels lie on the candidate's bones (or its joints' discs)
    par = s["parents"]
    bones = [(hl.index(par[j]), k) for k, j in enumerate(hl) if par[j] in hl]

    def off(p):
        a = np.array([p[i] for i, _ in bones]) if bones else p
        b = np.array([p[k] for _, k in bones]) if bones else p
        return segment_distance(px_all, np.vstack([a, p]), np.vstack([b, p]))
    d = np.minimum(off(pts), off(was))
    assert np.mean(d <= 6.0) >= 0.97, f"{np.mean(d > 6):.1%} of the highlight is away from the candidate"
    return s["highlight"], img


@BIG_SCREEN
def test_the_highlighted_candidates_pixels_sit_where_its_joints_project_and_the_pedal_cycles(studio):
    r = studio("squid", "--stream", "walk")
    r.key("m")
    r.wait(lambda s: s["matching"]["active"] and s["highlight"], 60, "matching candidates")
    first, _ = check_highlight(r)
    # the foot pedal (Page Down): a tap shows the next candidate
    n = len(r.entries())
    r.key("Next")
    r.wait_entry("cycle", after=n)
    second, _ = check_highlight(r)
    assert second != first
    # orbit with the right button: matching ranks through the new camera, the highlight follows
    cam0 = r.status()["camera"]
    x, y, w, h = r.status()["viewport"]
    n = len(r.entries())
    r.drag(x + w * 0.5, y + h * 0.5, x + w * 0.5 + 120, y + h * 0.5 + 40, button=3)
    e = r.wait_entry("match", after=n)
    assert e["ok"] and r.status()["camera"] != cam0
    np.testing.assert_allclose(np.linalg.norm(e["view"][0]), 1.0, atol=1e-5)
    check_highlight(r)
    # holding the pedal selects
    n = len(r.entries())
    r.hold("Next", 1.0)
    e = r.wait_entry("select", after=n)
    assert e["ok"] and r.status()["matching"]["active"] is False


def lane_bands(img, status) -> list[tuple[int, int]]:
    """Rows of the timeline panel holding a take's bar colour, as (first, last) bands."""
    x0, y0, x1, y1 = status["widgets"]["ruler"]
    rows = colour_mask(img[int(y1):, int(x0):int(x1)], LANE, 12).sum(1) > 20
    bands, start = [], None
    for i, on in enumerate(list(rows) + [False]):
        if on and start is None:
            start = i
        if not on and start is not None:
            bands.append((int(y1) + start, int(y1) + i - 1))
            start = None
    return bands


def second_pass(r: StudioRun, seconds: float) -> dict:
    """Match again, click a candidate on another part in the list, select it, record."""
    e = r.select_another_part()
    assert e["ok"], e
    return r.record_pass(seconds)


@BIG_SCREEN
def test_takes_count_in_lanes_mute_solo_shift_delete_undo_and_the_log_replays(studio, tmp_path):
    r = studio("squid", "--stream", "walk", "--count-in", "1")
    r.key("m")
    r.wait(lambda s: s["matching"]["candidates"], 60, "candidates")
    r.key("Return")
    assert r.wait_entry("select")["ok"]
    r.key("r")
    s = r.wait(lambda s: s["count_in"] is not None, 30, "the count-in")
    assert 0 < s["count_in"] <= 1.0 and not s["recording"]
    r.wait(lambda s: s["recording"], 30, "recording after the count-in")
    t0 = r.status()["time"]
    r.wait(lambda s: s["time"] >= t0 + 2.0, 60, "2 s of recording")
    r.key("r")
    s = r.wait(lambda s: len(s["takes"]) == 1, 60, "take 1")
    s = second_pass(r, 1.5)
    lanes = s["takes"]
    assert [ln["name"] for ln in lanes] == ["take 1", "take 2"]
    assert not set(lanes[0]["parts"]) & set(lanes[1]["parts"])
    # one lane per take on screen
    r.frames_pass(3)
    img, s = r.screenshot(), r.status()
    bands = lane_bands(img, s)
    assert len(bands) == 2, bands
    for (b0, b1), name in zip(bands, ["take 1", "take 2"]):
        ry = s["lane_rects"][name]
        assert abs(b0 - ry[1]) <= 3 and abs(b1 - ry[3]) <= 3
    # mute take 1, then solo it (take 2 muted, take 1 playing)
    r.click_widget("lane_mute_0")
    r.wait(lambda s: s["takes"][0]["muted"], 30, "take 1 muted")
    r.click_widget("lane_solo_0")
    s = r.wait(lambda s: not s["takes"][0]["muted"] and s["takes"][1]["muted"], 30, "take 1 solo")
    # drag take 2's bar 80 px later: its parts' motion is shifted in time
    x0, y0, x1, y1 = s["lane_rects"]["take 2"]
    start0 = s["takes"][1]["start"]
    n = len(r.entries())
    r.drag((x0 + x1) / 2, (y0 + y1) / 2, (x0 + x1) / 2 + 80, (y0 + y1) / 2)
    e = r.wait_entry("edit", lambda e: e.get("op") == "time_shift", after=n)
    assert e["ok"] and e["seconds"] > 0
    s = r.wait(lambda s: s["takes"][1]["start"] > start0 + 0.1, 30, "take 2 later")
    r.key("ctrl+z")
    r.wait(lambda s: abs(s["takes"][1]["start"] - start0) < 1e-6, 30, "undo of the shift")
    # delete take 2, undo brings it back, redo deletes it again, undo again
    r.click_widget("lane_delete_1")
    r.wait(lambda s: len(s["takes"]) == 1, 30, "take 2 deleted")
    r.key("ctrl+z")
    r.wait(lambda s: len(s["takes"]) == 2, 30, "take 2 back")
    r.key("ctrl+shift+z")
    r.wait(lambda s: len(s["takes"]) == 1, 30, "redo of the delete")
    r.key("ctrl+z")
    r.wait(lambda s: len(s["takes"]) == 2, 30, "take 2 back again")
    path = str(tmp_path / "two-takes.animesh")
    assert r.save_as(path)["ok"]
    s = r.wait(lambda s: not s["dirty"] and s["title"].endswith("two-takes.animesh"), 30, "saved title")
    r.key("ctrl+q", settle=False)
    assert r.proc.wait(60) == 0
    ch, _ = open_project(path)
    assert [t.name for t in ch.takes] == ["take 1", "take 2"]
    assert [t.muted for t in ch.takes] == [False, True]
    # the studio's session log, replayed headless, gives the same project
    log = r.log()
    session, moved = replay_log(log["entries"], tmp_path / "replay")
    assert all(e["ok"] for e in session.entries if e["do"] != "end")
    assert open(path, "rb").read() == open(moved[path], "rb").read()


@BIG_SCREEN
def test_a_cut_part_dragged_onto_a_node_is_merged_there_and_moves_on_screen(studio, tmp_path):
    r = studio("squid")
    r.key("c")
    r.wait(lambda s: s["tool"] == "cut", 30, "the cut tool")
    r.click(*r.bone_point("tentacle0_6", 0.5))
    e = r.wait_entry("edit", lambda e: e.get("op") == "cut")
    assert e["ok"] and e["bone"] == "tentacle0_6" and 0.3 < e["at"] < 0.7, e
    r.wait(lambda s: "tentacle0_6_root" in s["joints"], 30, "the cut")
    r.frames_pass(3)
    before_img, before = r.screenshot(), r.status()
    part = ["tentacle0_6_root"] + [f"tentacle0_{k}" for k in range(7, 12)]
    old = np.array([before["joints_screen"][before["joints"].index(n)] for n in part])
    r.key("q")
    grab = r.bone_point("tentacle0_9", 0.5)
    drop = r.joint_xy("mantle_tip")
    r.drag(*grab, *drop)
    e = r.wait_entry("edit", lambda e: e.get("op") in ("merge", "transform"))
    assert e["op"] == "merge" and e["ok"] and e["part"] == "tentacle0_6_root" and e["onto"] == "mantle_tip", e
    r.wait(lambda s: s["parents"][s["joints"].index("tentacle0_6_root")] == s["joints"].index("mantle_tip"),
               30, "the part under mantle_tip")
    r.frames_pass(3)
    after_img, after = r.screenshot(), r.status()
    new = np.array([after["joints_screen"][after["joints"].index(n)] for n in part])
    moved = np.linalg.norm(new - old, axis=1)
    assert moved.min() > 30, moved
    # the part's root now sits on mantle_tip, where the drag ended
    assert np.linalg.norm(new[0] - np.asarray(after["joints_screen"][after["joints"].index("mantle_tip")])) < 3
    # on screen: where the part was is now different (background or other parts), and where it went too
    def patch(img, xy, r_=4):
        x, y = int(round(xy[0])), int(round(xy[1]))
        return img[y - r_:y + r_ + 1, x - r_:x + r_ + 1].astype(int)
    old_changed = [np.abs(patch(after_img, p) - patch(before_img, p)).mean() for p in old[2:]]
    new_changed = [np.abs(patch(after_img, p) - patch(before_img, p)).mean() for p in new[2:]]
    assert np.median(old_changed) > 20 and np.median(new_changed) > 20, (old_changed, new_changed)


@BIG_SCREEN
@require_validator()
def test_the_papers_loop_on_the_fox_open_stream_match_record_cut_record_save_export(studio, tmp_path):
    # Rotations alone: the fox stays in view, where the cut is clicked after the take.
    r = studio("--count-in", "0.5", "--root-motion", "off")
    e = r.open_file(os.path.abspath(FOX))
    assert e["ok"] and e["result"]["joints"] == 24, e
    r.click_widget("connect_stream")  # the stream field says "walk"
    assert r.wait_entry("source")["ok"]
    r.key("m")
    r.wait(lambda s: s["matching"]["candidates"], 60, "candidates")
    r.key("Return")
    sel = r.wait_entry("select")
    assert sel["ok"], sel
    s = r.record_pass(3.0)
    assert s["takes"][0]["duration"] >= 3.0 - 0.05
    r.key("c")
    r.click(*r.bone_point("b_Tail02_013", 0.5))
    cut = r.wait_entry("edit", lambda e: e.get("op") == "cut")
    assert cut["ok"], cut
    s = second_pass(r, 2.0)
    assert len(s["takes"]) == 2
    project_path = str(tmp_path / "fox.animesh")
    assert r.save_as(project_path)["ok"]
    glb = str(tmp_path / "fox.glb")
    e = r.save_as(glb, keys="ctrl+e", kind="export")
    assert e["ok"], e
    report = validate(glb)
    assert report["issues"]["numErrors"] == 0, report["issues"]
    assert report["info"]["animationCount"] >= 1
    ch, _ = open_project(project_path)
    assert len(ch.takes) == 2 and "b_Tail02_013_cut" in ch.skeleton.names
    r.key("ctrl+q", settle=False)
    assert r.proc.wait(60) == 0
    session, moved = replay_log(r.log()["entries"], tmp_path / "replay")
    assert open(project_path, "rb").read() == open(moved[project_path], "rb").read()


def test_a_bad_file_in_open_shows_its_one_line_error_in_the_window(studio, tmp_path):
    bad = tmp_path / "broken.glb"
    bad.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    r = studio("squid", "--camera-device", "spacemouse", size="1024x640")  # no SpaceMouse here: the camera stays
    for path, word in ((str(bad), "broken.glb"), (str(tmp_path / "missing.bvh"), "missing.bvh")):
        e = r.open_file(path)
        assert not e["ok"]
        s = r.wait(lambda s: s["dialog_error"], 30, "the error in the dialog")
        err = s["dialog_error"]
        assert word in err and "\n" not in err and "Traceback" not in err, err
        assert not s["message_ok"] and s["message"] == err
        r.key("Escape")
        r.wait(lambda s: s["dialog"] is None, 30, "the dialog closed")
    s = r.status()
    assert s["joints"] and s["internal_errors"] == 0  # the squid is still there
    assert "Traceback" not in r.output()
    # the window is resizable: the panels and the viewport follow, the render fills the viewport
    xdotool(r.display, "windowsize", r.wid, 900, 560)
    s = r.wait(lambda s: s["window"] == [900, 560], 30, "the new size")
    s = r.frames_pass(3)
    vx, vy, vw, vh = s["viewport"]
    assert vx + vw <= 900 and vy + vh <= 560 and s["render"] == [int(round(vw)), int(round(vh))]
    x, y = r.joint_xy("mantle_tip")
    assert vx <= x <= vx + vw and vy <= y <= vy + vh


def test_bad_arguments_and_a_missing_display_are_one_line_and_exit_2(run_cli, xvfb, tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    rc, out, err = run_cli("studio", "squid", "--out", tmp_path / "o")
    assert rc == 2 and "needs a display" in err and len(err.strip().splitlines()) == 1
    monkeypatch.setenv("DISPLAY", xvfb)
    for args, word in ((["nosuch.glb"], "nosuch.glb"), (["squid", "--msaa", "3"], "--msaa"),
                       (["squid", "--size", "10x10"], "--size"), (["squid", "--stream", "nosuch.bvh"], "nosuch.bvh")):
        rc, out, err = run_cli("studio", *args, "--out", tmp_path / "o")
        assert rc == 2 and word in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_closing_with_unsaved_changes_asks_first(studio, tmp_path):
    r = studio("squid", size="1024x640")
    r.key("c")
    r.click(*r.bone_point("arm1_4", 0.5))
    assert r.wait_entry("edit", lambda e: e.get("op") == "cut")["ok"]
    r.wait(lambda s: s["dirty"] and s["title"].endswith("*"), 30, "unsaved title")
    r.key("ctrl+q")
    r.wait(lambda s: s["asking_close"], 30, "the question")
    r.click_widget("close_cancel")
    r.wait(lambda s: not s["asking_close"], 30, "cancel")
    assert r.proc.poll() is None
    r.key("ctrl+q")
    r.wait(lambda s: s["asking_close"], 30, "the question again")
    r.click_widget("close_discard", settle=False)  # the studio closes
    assert r.proc.wait(60) == 0


def stroke(r: StudioRun, points) -> None:
    r.move(*points[0])
    r.frames_pass(2)
    xdotool(r.display, "mousedown", 1)
    for p in points[1:]:
        r.move(*p)
    r.frames_pass(2)
    xdotool(r.display, "mouseup", 1)
    r.frames_pass(2)


@BIG_SCREEN
def test_pose_by_dragging_bind_by_hand_and_a_sketched_part_merged_by_dragging(studio, tmp_path):
    # Root motion off: a squid that walks with the bound chain moves the drop target away
    # while a drag is in flight on a slow frame.
    r = studio("squid", "--stream", "walk", "--root-motion", "off")
    # pose: drag the tip of the left tentacle's last bone sideways
    r.key("g")
    tip0 = np.array(r.joint_xy("tentacle0_11"))
    pivot = np.array(r.joint_xy("tentacle0_10"))
    grab = pivot + 0.8 * (tip0 - pivot)
    side = np.array([-(tip0 - pivot)[1], (tip0 - pivot)[0]])
    r.drag(*grab, *(grab + 0.8 * side))
    e = r.wait_entry("edit", lambda e: e.get("op") == "pose")
    assert e["ok"] and e["bone"] == "tentacle0_11"
    s = r.frames_pass(3)
    tip1 = np.array(r.joint_xy("tentacle0_11"))
    assert np.linalg.norm(tip1 - tip0) > 0.3 * np.linalg.norm(tip0 - pivot)
    # bind by hand: a chain of the performer (the inset), a chain of the squid, Ctrl+B
    r.key("b")
    perf = r.wait(lambda s: "performer" in s, 30, "the performer inset")["performer"]
    r.click(*perf["screen"][perf["joints"].index("LeftForeArm")])
    r.click(*r.bone_point("arm2_4", 0.5))
    s = r.wait(lambda s: s["bind_pairs"], 30, "a pair")
    assert s["bind_pairs"][0].split("=")[1].split(",")[0] == "arm2_0"
    assert "LeftForeArm" in s["bind_pairs"][0].split("=")[0]
    r.key("ctrl+b")
    e = r.wait_entry("bind")
    assert e["ok"], e
    # sketch: a round stroke left of the squid becomes a shape of its own ...
    r.key("d")
    x, y, w, h = r.status()["viewport"]
    c = np.array([x + 0.2 * w, y + 0.3 * h])
    pts = [c + 45 * np.array([math.cos(a), 0.6 * math.sin(a)]) for a in np.linspace(0, 2 * math.pi, 40)]
    n_shapes = len(r.status()["shapes"])
    stroke(r, pts)
    e = r.wait_entry("edit", lambda e: e.get("op") == "sketch", timeout=90)
    assert e["ok"], e
    s = r.wait(lambda s: len(s["shapes"]) == n_shapes + 1, 30, "the sketched shape")
    root = s["shapes"][-1]
    # ... which, dragged onto the mantle, is merged there
    r.key("q")
    names = s["joints"]
    kids = [j for j, p in enumerate(s["parents"]) if p >= 0 and names[p].startswith(root.split("_")[0])]
    grab = r.bone_point(names[kids[0]], 0.5) if kids else r.joint_xy(root)
    r.drag(*grab, *r.joint_xy("mantle_1"))
    e = r.wait_entry("edit", lambda e: e.get("op") in ("merge", "transform"))
    assert e["op"] == "merge" and e["ok"] and e["onto"] == "mantle_1", e
    s = r.wait(lambda s: len(s["shapes"]) == n_shapes, 30, "the merge")
    r.key("ctrl+z")
    r.wait(lambda s: len(s["shapes"]) == n_shapes + 1, 30, "undo of the merge")
