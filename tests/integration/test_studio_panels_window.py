"""The studio's lists and panels in a real window under Xvfb, driven by real X input
(xdotool): the candidate list that holds still under the pointer and under a held click, the
playhead at 0 until play or record, a moved take's loop, the outliner, the undo history, and
the timeline's zoom, trim and split. The status file says where things are and when
something happened; the clicks and keys are real X events."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from animesh.benchmarks.xdrive import StudioRun, xdotool
from support.studio_window import BIG_SCREEN, centre

pytestmark = [pytest.mark.gl, pytest.mark.slow]


def live_keys(s: dict) -> list[str]:
    return [c["key"] for c in s["matching"]["candidates"]]


def shown_keys(s: dict) -> list[str]:
    return [c["key"] for c in s["matching"]["shown"]]


@BIG_SCREEN
def test_a_held_click_on_a_candidate_row_selects_what_it_showed_while_the_ranking_changes(studio):
    r = studio("squid", "--stream", "walk")
    r.key("m")
    r.wait(lambda s: len(s["matching"]["candidates"]) >= 4, 60, "candidates")
    r.move(*centre(r.widget("candidate_0")))
    s = r.wait(lambda s: s["matching"]["frozen"], 30, "the list frozen under the pointer")
    shown = shown_keys(s)
    # N and P walk the rows in the order shown (the live ranking reorders under them)
    walked = 0
    for step, key in (("n", 1), ("n", 1), ("p", -1)):
        cur = r.status()["matching"]["current"]
        want = shown[(shown.index(cur) + key) % len(shown)]
        n = len(r.entries())
        r.key(step)
        s = r.wait(lambda s: s["matching"]["current"] == want or want not in live_keys(s), 30, f"{step} to {want}")
        walked += s["matching"]["current"] == want
        assert shown_keys(s) == shown, "the list reordered under the pointer"
        assert any(e["do"] == "cycle" for e in r.entries()[n:])
    assert walked >= 2, "N/P landed on the next row shown too rarely"
    # a long press on a row, held while the live ranking changes, picks that row's candidate
    cur = r.status()["matching"]["current"]
    k = next(i for i, key in enumerate(shown) if key != cur and i >= 2)
    want = shown[k]
    r.move(*centre(r.widget(f"candidate_{k}")))
    s0 = r.frames_pass(2)
    order0 = live_keys(s0)
    xdotool(r.display, "mousedown", 1)
    try:
        s = r.wait(lambda s: live_keys(s) != order0, 60, "the live ranking to change during the hold")
        r.frames_pass(20)  # the button stays down for many more frames
        for _ in range(5):
            s = r.frames_pass(2)
            assert shown_keys(s) == shown, "the rows changed while the button was held"
            assert s["matching"]["frozen"]
    finally:
        xdotool(r.display, "mouseup", 1)
    s = r.wait(lambda s: s["matching"]["current"] == want or want not in live_keys(s)
               or "no longer" in s["message"], 30, "the clicked candidate under the cursor")
    assert s["matching"]["current"] == want, (s["message"], want, live_keys(s))
    # moving away lets the list follow the ranking again
    vx, vy, vw, vh = s["viewport"]
    r.move(vx + vw / 2, vy + vh / 2)
    r.wait(lambda s: not s["matching"]["frozen"], 30, "the list thawed")


@BIG_SCREEN
def test_the_first_take_starts_at_0_and_a_moved_take_loops_over_its_new_span(studio):
    r = studio("squid", "--stream", "walk", "--count-in", "0.5")
    s = r.wait(lambda s: s["time"] >= 2.0, 60, "2 s of session time")
    assert s["playhead"] == 0.0 and not s["playing"]
    r.key("m")
    r.wait(lambda s: s["matching"]["candidates"], 60, "candidates")
    r.key("Return")
    assert r.wait_entry("select")["ok"]
    s = r.record_pass(1.5)
    take = s["takes"][0]
    assert take["start"] == 0.0 and take["duration"] >= 1.45
    # drag the bar later: the loop wraps at the end of the take where it plays now
    x, y = centre(s["lane_rects"]["take 1"])
    r.drag(x, y, x + 90, y)
    e = r.wait_entry("edit", lambda e: e.get("op") == "time_shift")
    assert e["ok"] and e["seconds"] > 0.3, e
    s = r.wait(lambda s: s["takes"][0]["start"] > 0.3, 30, "the take moved")
    end = s["takes"][0]["start"] + s["takes"][0]["duration"]
    r.key("l")
    r.wait(lambda s: s["loop"] and s["playing"], 30, "loop on, playing")
    seen = {"phase": 0, "max": 0.0}

    def wrapped_twice(s):
        p = s["playhead"]
        if seen["phase"] == 0 and p < 0.3:
            seen["phase"] = 1
        elif seen["phase"] == 1:
            seen["max"] = max(seen["max"], p)
            if seen["max"] > 1.0 and p < 0.3:
                return True
        return False
    r.wait(wrapped_twice, 60, "the loop to wrap")
    assert end - 0.35 <= seen["max"] <= end + 0.05, (seen, end)


def patch_colour(img, xy, r_=3) -> np.ndarray:
    x, y = int(round(xy[0])), int(round(xy[1]))
    return img[y - r_:y + r_ + 1, x - r_:x + r_ + 1].reshape(-1, 3).astype(float).mean(0)


def reveal(r: StudioRun, wid: str, tab: str = "tab_outliner", steps: int = 40) -> None:
    """Scroll the list under the tab with the wheel (down, then up) until it shows ``wid``."""
    x0, _, x1, y1 = r.widget(tab)
    for k in range(steps):
        s = r.frames_pass(2)
        if wid in s["widgets"]:
            r.widget(wid)  # once it holds still
            return
        r.move((x0 + x1) / 2 + 60, y1 + 80)
        xdotool(r.display, "click", "5" if k < steps // 2 else "4")
    raise AssertionError(f"{wid} never came into view")


def joints_of(s, prefix):
    return [n for n in s["joints"] if n.startswith(prefix)]


@BIG_SCREEN
def test_a_copy_sits_beside_its_original_selected_and_tinted_the_outliner_selects_it_hidden(studio, tmp_path):
    r = studio("squid")
    r.key("q")
    r.click(*r.bone_point("arm1_4", 0.5))
    r.wait(lambda s: s["selected_joint"] == "arm1_4", 30, "arm1_4 selected")
    n = len(r.entries())
    r.key("ctrl+c")
    s = r.wait(lambda s: "copy_arm1_4" in s["shapes"] and s["selected_joint"] == "copy_arm1_4", 30, "the copy")
    ops = [e.get("op") for e in r.entries()[n:] if e["do"] == "edit"]
    assert ops == ["copy", "transform"], ops
    r.key("f")  # frame all: the copy and the squid in view
    s = r.frames_pass(3)
    names = s["joints"]
    orig = np.array([s["joints_screen"][names.index(f"arm1_{k}")] for k in range(4, 9)])
    copy = np.array([s["joints_screen"][names.index(f"copy_arm1_{k}")] for k in range(4, 9)])
    # beside it on screen, not on top of it, and the whole copy is the tinted part
    assert np.linalg.norm(copy - orig, axis=1).min() > 20, (orig, copy)
    (tinted, rgb), = s["tints"]
    assert sorted(tinted) == sorted(joints_of(s, "copy_arm1_"))
    img_selected = r.screenshot()
    # select the original instead (in the outliner): the copy loses its tint, the original gets it
    r.click_widget("tab_outliner")
    reveal(r, "outliner_vis_copy_arm1_4")
    r.click_widget("outliner_vis_copy_arm1_4")
    s = r.wait(lambda s: s["hidden"] == ["copy_arm1_4"], 30, "the copy hidden")
    r.frames_pass(3)
    img_hidden = r.screenshot()
    changed = [np.abs(patch_colour(img_hidden, p) - patch_colour(img_selected, p)).max() for p in copy[1:]]
    assert np.median(changed) > 25, changed   # where the copy was drawn is background now
    kept = [np.abs(patch_colour(img_hidden, p) - patch_colour(img_selected, p)).max() for p in orig[1:]]
    assert np.median(kept) < 10, kept          # the original is drawn as before
    # the viewport cannot pick a hidden part; the outliner selects it
    r.click(*r.bone_point("arm1_6", 0.5))
    r.wait(lambda s: s["selected_joint"] == "arm1_6", 30, "arm1_6 selected in the viewport")
    reveal(r, "outliner_copy_arm1_4")
    r.click_widget("outliner_copy_arm1_4")
    r.wait(lambda s: s["selected_joint"] == "copy_arm1_4", 30, "the hidden copy selected in the outliner")
    r.key("Delete")
    s = r.wait(lambda s: "copy_arm1_4" not in s["shapes"], 30, "the copy deleted")
    assert s["hidden"] == [] and s["selected_joint"] is None
    # the history names each edit; undo and redo say what they did
    r.click_widget("tab_history")
    s = r.wait(lambda s: "history_2" in s["widgets"], 30, "the history list")
    assert [h for h in s["history"]] == [["copy arm1_4 as copy_arm1_4", True], ["move copy_arm1_4", True],
                                         ["delete copy_arm1_4", True]]
    r.key("ctrl+z")
    s = r.wait(lambda s: not s["history"][2][1], 30, "the delete undone")
    assert s["message"] == "undid delete copy_arm1_4" and "copy_arm1_4" in s["shapes"]
    r.key("ctrl+z")
    s = r.wait(lambda s: not s["history"][0][1], 30, "the copy undone (one action: copy and move)")
    assert s["message"] == "undid move copy_arm1_4, copy arm1_4 as copy_arm1_4"
    r.click_widget("history_2")  # redo up to and with the delete
    s = r.wait(lambda s: all(done for _, done in s["history"]), 30, "redone to the last edit")
    assert "copy_arm1_4" not in s["shapes"]
    img = r.screenshot()
    Image.fromarray(img).save(tmp_path / "history.png")  # evidence: the history panel after the redo


COUNT_IN = np.array([255, 214, 60])   # the count-in digits' colour (app/studio/window.py)


def no_overlap(labels) -> bool:
    return all(a[2] < b[1] for a, b in zip(labels, labels[1:]))


@BIG_SCREEN
def test_count_in_digits_are_large_centred_and_outlined_and_the_timeline_zooms_scrolls_and_seeks(studio, tmp_path):
    # Rotations alone: the squid stays behind the digits while they are read off the screen.
    r = studio("squid", "--stream", "walk", "--count-in", "5", "--root-motion", "off")
    r.key("m")
    r.wait(lambda s: s["matching"]["candidates"], 60, "candidates")
    r.key("Return")
    assert r.wait_entry("select")["ok"]
    r.key("r")
    s = r.wait(lambda s: s["count_in_box"] is not None, 30, "the count-in digits")
    img = r.screenshot()
    s2 = r.status()
    Image.fromarray(img).save(tmp_path / "count-in.png")  # evidence
    vx, vy, vw, vh = s["viewport"]
    bx, by, bw, bh = s["count_in_box"]
    assert abs(bx + bw / 2 - (vx + vw / 2)) < 0.05 * vw and abs(by + bh / 2 - (vy + vh / 2)) < 0.05 * vh
    assert bh >= 0.3 * vh
    if s2["count_in"] is not None:  # still counting in when the screenshot was taken
        box = img[int(by):int(by + bh), int(bx):int(bx + bw)]
        lit = np.abs(box.astype(int) - COUNT_IN).max(axis=2) <= 30
        assert lit.mean() > 0.15, lit.mean()              # drawn large, over the squid and all
        dark = box.max(axis=2) < 40
        grown = np.zeros_like(lit)
        grown[1:-1, 1:-1] = lit[:-2, 1:-1] | lit[2:, 1:-1] | lit[1:-1, :-2] | lit[1:-1, 2:]
        edge = grown & ~lit
        assert dark[edge].mean() > 0.5, dark[edge].mean()  # each segment outlined in dark
    r.wait(lambda s: s["recording"], 60, "recording")
    t0 = r.status()["time"]
    r.wait(lambda s: s["time"] >= t0 + 1.5, 60, "1.5 s of recording")
    r.key("r")
    r.wait(lambda s: len(s["takes"]) == 1, 60, "the take")
    r.key("space")
    s = r.wait(lambda s: not s["playing"], 30, "paused")
    # zoom in three times: the scale grows 1.5 times a step and the ruler labels never overlap
    tv = s["timeline_view"]
    assert no_overlap(tv["ruler_labels"]) and len(tv["ruler_labels"]) >= 3
    for k in range(3):
        px = r.status()["timeline_view"]["px_per_s"]
        r.click_widget("zoom_in")
        s = r.wait(lambda s: s["timeline_view"]["px_per_s"] > 1.4 * px, 30, "zoomed in")
        assert no_overlap(s["timeline_view"]["ruler_labels"]), s["timeline_view"]["ruler_labels"]
    # the wheel over the track scrolls it; Ctrl+wheel zooms about the pointer
    x0, y0, x1, y1 = r.widget("ruler")
    r.move((x0 + x1) / 2, (y0 + y1) / 2)
    r.frames_pass(2)
    start = r.status()["timeline_view"]["from"]
    xdotool(r.display, "click", "5")
    s = r.wait(lambda s: s["timeline_view"]["from"] > start, 30, "scrolled later")
    px = s["timeline_view"]["px_per_s"]
    xdotool(r.display, "keydown", "ctrl")
    xdotool(r.display, "click", "4")
    xdotool(r.display, "keyup", "ctrl")
    s = r.wait(lambda s: s["timeline_view"]["px_per_s"] > 1.2 * px, 30, "zoomed by the wheel")
    assert no_overlap(s["timeline_view"]["ruler_labels"])
    r.click_widget("zoom_all")
    r.wait(lambda s: s["timeline_view"]["zoom"] == 1.0, 30, "the whole timeline")
    # type a time: the playhead goes there
    r.click_widget("goto")
    r.key("ctrl+a", "BackSpace")
    r.type("0.75")
    n = len(r.entries())
    r.key("Return")
    e = r.wait_entry("seek", after=n)
    assert e["ok"] and e["t_timeline"] == 0.75
    r.wait(lambda s: s["playhead"] == 0.75, 30, "the playhead at 0.75 s")
