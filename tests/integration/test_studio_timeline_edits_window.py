"""Renaming, splitting, trimming and the loop's points in the studio's real window under Xvfb,
driven by real X input (xdotool): a part renamed in the outliner, a take renamed in the
timeline, split at the playhead with S, trimmed by dragging its bar's end, the loop's in and
out points set at the playhead and played between, and the project saved with all of it. The
status file says when each thing happened; the clicks, drags and keys are real X events."""
from __future__ import annotations

import pytest
from PIL import Image

from animesh.benchmarks.xdrive import StudioRun
from animesh.scenes.project import open_project
from support.studio_window import BIG_SCREEN, centre

pytestmark = [pytest.mark.gl, pytest.mark.slow]


def type_into(r: StudioRun, wid: str, text: str) -> int:
    """Click field ``wid``, replace what it holds with ``text``, Enter; the log's length before."""
    r.click_widget(wid)
    r.key("ctrl+a", "BackSpace")
    r.type(text)
    n = len(r.entries())
    r.key("Return")
    return n


def go_to(r: StudioRun, t: float) -> None:
    n = type_into(r, "goto", f"{t:g}")
    assert r.wait_entry("seek", after=n)["ok"]
    r.wait(lambda s: abs(s["playhead"] - t) < 1e-6, 30, f"the playhead at {t:g} s")


def takes(s) -> list[tuple[str, float, float]]:
    return [(ln["name"], ln["start"], ln["duration"]) for ln in s["takes"]]


@BIG_SCREEN
def test_rename_split_trim_and_loop_points_with_real_input_and_the_project_keeps_them(studio, tmp_path):
    r = studio("squid", "--stream", "walk", "--count-in", "0")
    r.key("m")
    r.wait(lambda s: s["matching"]["candidates"], 60, "candidates")
    r.key("Return")
    assert r.wait_entry("select")["ok"]
    s = r.record_pass(2.0)
    r.key("x")  # the live link released: the take alone moves the squid
    r.wait_entry("release")
    r.key("space")  # paused: the parts hold still to be clicked
    r.wait(lambda s: not s["playing"], 30, "paused")
    # a part renamed in the outliner: click it in the viewport, type its new name
    r.key("q")
    r.click(*r.bone_point("arm1_4", 0.5))
    r.wait(lambda s: s["selected_joint"] == "arm1_4", 30, "arm1_4 selected")
    r.click_widget("tab_outliner")
    n = type_into(r, "rename_joint", "grabber")
    e = r.wait_entry("edit", lambda e: e.get("op") == "rename", after=n)
    assert e["ok"] and e["from"] == "arm1_4" and e["to"] == "grabber", e
    s = r.wait(lambda s: "grabber" in s["joints"] and s["selected_joint"] == "grabber", 30, "the part renamed")
    assert "arm1_4" not in s["joints"] and s["history"][-1] == ["rename arm1_4 to grabber", True]
    # a take renamed in the timeline: click its bar, type its name
    r.click(*centre(s["lane_rects"]["take 1"]))
    r.wait(lambda s: s["selected_take"] == "take 1", 30, "take 1 selected")
    n = type_into(r, "take_name", "wave")
    s = r.wait(lambda s: [t[0] for t in takes(s)] == ["wave"] and s["selected_take"] == "wave", 30, "the take renamed")
    assert s["history"][-1] == ["rename take 1 to wave", True]
    duration = s["takes"][0]["duration"]
    # split at the playhead: type a time, S
    go_to(r, 1.0)
    r.key("s")
    s = r.wait(lambda s: len(s["takes"]) == 2, 30, "the take split in two")
    (a, a0, ad), (b, b0, bd) = takes(s)
    assert (a, b) == ("wave", "wave (2)") and a0 == 0.0 and abs(b0 - 1.0) < 1e-6
    assert abs(ad + bd - duration) < 1e-6 and s["selected_take"] == "wave (2)"
    assert s["history"][-1] == ["split wave at 1.00 s", True]
    # trim the second half by dragging its bar's right end to the left
    x0, y0, x1, y1 = s["lane_rects"]["wave (2)"]
    px = s["timeline_view"]["px_per_s"]
    n = len(r.entries())
    r.drag(x1 - 2, (y0 + y1) / 2, x1 - 2 - 0.4 * px, (y0 + y1) / 2)
    e = r.wait_entry("edit", lambda e: e.get("op") == "trim_take", after=n)
    assert e["ok"] and e["take"] == "wave (2)" and "start" not in e, e
    s = r.wait(lambda s: s["takes"][1]["duration"] < bd - 0.3, 30, "the second half trimmed")
    assert abs(s["takes"][1]["start"] - 1.0) < 1e-6 and abs(s["takes"][1]["duration"] - (bd - 0.4)) < 0.1
    # the loop's in and out points at the playhead, then it plays between them
    go_to(r, 0.25)
    r.key("ctrl+Home")
    r.wait(lambda s: s["loop_points"][0] == 0.25, 30, "the loop's in point")
    go_to(r, 1.25)
    r.key("ctrl+End")
    s = r.wait(lambda s: s["loop_points"] == [0.25, 1.25], 30, "the loop's out point")
    Image.fromarray(r.screenshot()).save(tmp_path / "timeline.png")  # evidence: two takes, the loop band
    r.key("l")
    r.key("space")
    r.wait(lambda s: s["loop"] and s["playing"], 30, "loop on, playing")
    seen = {"wraps": 0, "last": None, "max": 0.0, "min": 9.0}

    def wrapped_twice(s):
        p = s["playhead"]
        if seen["last"] is not None and p < seen["last"] - 0.3:
            seen["wraps"] += 1
        if seen["wraps"] >= 1:
            seen["max"], seen["min"] = max(seen["max"], p), min(seen["min"], p)
        seen["last"] = p
        return seen["wraps"] >= 3

    r.wait(wrapped_twice, 90, "the loop to wrap")
    assert 0.25 - 1e-6 <= seen["min"] < 0.6 and 0.9 < seen["max"] <= 1.25 + 1e-6, seen
    # save, reopen headless: the new names, both takes and the loop's points are in the project
    path = tmp_path / "edited.animesh"
    assert r.save_as(str(path))["ok"]
    ch, log = open_project(path)
    assert "grabber" in ch.skeleton.names and "arm1_4" not in ch.skeleton.names
    assert [t.name for t in ch.takes] == ["wave", "wave (2)"] and ch.loop_points() == (0.25, 1.25)
    assert [op.name for op in log.ops][-6:] == ["rename", "rename_take", "split_take", "trim_take", "set_loop",
                                                 "set_loop"]
    # and Ctrl+Z undoes the last of it, saying what
    r.key("ctrl+z")
    s = r.wait(lambda s: s["loop_points"][0] == 0.25 and s["loop_points"][1] != 1.25, 30, "the out point undone")
    assert s["message"] == "undid loop in 0.25 s out 1.25 s"
    # the loop's out point dragged on the ruler's lower edge to about 0.75 s
    tv = s["timeline_view"]
    marks, px, origin = tv["loop_marks"], tv["px_per_s"], tv["origin"]
    n = len(r.entries())
    r.drag(marks["out"], marks["y"], origin + 0.75 * px, marks["y"])
    e = r.wait_entry("edit", lambda e: e.get("op") == "set_loop", after=n)
    assert e["ok"] and e["in"] == 0.25 and abs(e["out"] - 0.75) < 3 / px, e
    s = r.wait(lambda s: abs(s["loop_points"][1] - 0.75) < 3 / px, 30, "the out point dragged")
    assert not any(x["do"] == "seek" for x in r.entries()[n:]), "the drag scrubbed instead"
