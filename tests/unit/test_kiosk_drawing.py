"""The drawing station: strokes a child draws are checked as the finger lifts (too small, not
closed, crossing itself, apart from the body: refused with a picture), a finished drawing
becomes a rigged creature by the sessions' sketch edits, joins the stage, is chosen by the next
child, and comes back after a restart the same day."""
from __future__ import annotations

import json

import numpy as np
import pytest

from animesh.app.kiosk.drawing import DrawingStation
from support.devtools import wait_until
from support.kiosk_runs import child, kiosk_config, run_plan

W, H = 480, 270


def ellipse(cx, cy, rx, ry, n=48, turns=1.0):
    a = np.linspace(0.0, 2 * np.pi * turns, n, endpoint=turns < 1.0)
    return np.stack([cx + rx * np.cos(a), cy + ry * np.sin(a)], axis=1)


def drag(points):
    """Mouse events drawing ``points``: press, drags, release."""
    return [("press", *points[0])] + [("drag", *p) for p in points[1:]] + [("release", *points[-1])]


def body_and_arms(st: DrawingStation, longer: int = 0):
    """A round body, an arm either side; ``longer`` -1 or 1: that arm a little longer (no
    child draws both the same)."""
    c = st.canvas
    cx, cy = 0.5 * (c[0] + c[2]), 0.5 * (c[1] + c[3])
    body = ellipse(cx, cy, 0.17 * H, 0.13 * H)
    more = [0.03 * H if sx == longer else 0.0 for sx in (-1, 1)]
    arms = [ellipse(cx + sx * (0.31 * H + m), cy - 0.03 * H, 0.16 * H + m, 0.04 * H) for sx, m in zip((-1, 1), more)]
    return body, arms


def drawing_config(folder, **kiosk):
    """A kiosk on the squid with the drawing station on, its state in ``folder``."""
    return kiosk_config(folder, screen={"width": W, "height": H}, draw={"enabled": True},
                        creature=[{"target": "squid", "attract_stream": ""}],
                        kiosk={"attract_after_seconds": 2.0, **kiosk})


def draw_then_play(tmp_path, longer: int = 0, seconds: float = 16.0, **kiosk):
    """A kiosk on the squid whose drawing station gets a body and two arms at 1 s; a child
    arrives at 4 s, arms out (``kiosk``: more [kiosk] keys). Returns the kiosk (not closed) and
    its config."""
    cfg = drawing_config(tmp_path / "state", **kiosk)
    made = {}

    def on_frame(k):
        if k.now > 1.0 and "drawn" not in made:
            st = k.drawn.station
            k.drawn.pointer([("press", *centre(st.invite_box))], k.now)
            assert st.active and k.director.update(k.now) == "drawing"
            body, arms = body_and_arms(st, longer)
            for s in (body, *arms):
                k.drawn.pointer(drag(s), k.now)
            k.drawn.pointer([("press", *centre(st.done_box))], k.now)
            made["drawn"] = k.now
            assert not st.active
    # A child arrives after the drawing, arms out: the creature just drawn is theirs.
    return run_plan(cfg, [child(1, 4.0, "wide", play=3.0)], seconds=seconds, on_frame=on_frame, draw=True,
                    lazy=True), cfg


def centre(box):
    return 0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])


def test_strokes_are_checked_as_the_finger_lifts():
    st = DrawingStation(W, H)
    assert st.pointer("press", *centre(st.canvas), 0.0, "attract") == ""   # not on the button
    assert st.pointer("press", *centre(st.invite_box), 0.0, "choosing") == ""  # only on attract
    assert st.pointer("press", *centre(st.invite_box), 0.0, "attract") == "open" and st.active
    body, arms = body_and_arms(st)
    cx, cy = centre(st.canvas)

    def draw(points, t=1.0):
        out = [st.pointer(k, x, y, t, "drawing") for k, x, y in drag(points)]
        return out[-1]
    assert draw(ellipse(cx, cy, 0.03 * H, 0.03 * H)) == "refused" and st.refusal == "small"
    assert draw(ellipse(cx, cy, 0.2 * H, 0.15 * H, turns=0.7)) == "refused" and st.refusal == "open"
    eight = np.concatenate([ellipse(cx - 0.1 * H, cy, 0.1 * H, 0.08 * H), ellipse(cx + 0.1 * H, cy, 0.1 * H, 0.08 * H)[::-1]])
    eight = np.concatenate([eight, eight[:1]])
    assert draw(eight) == "refused" and st.refusal == "crossing"
    assert not st.strokes
    assert st.pointer("press", *centre(st.done_box), 1.0, "drawing") == ""  # nothing drawn: done does nothing
    assert draw(body) == "stroke"
    far_away = ellipse(st.canvas[0] + 0.12 * H, st.canvas[1] + 0.1 * H, 0.07 * H, 0.05 * H)
    assert draw(far_away) == "refused" and st.refusal == "apart"
    assert draw(arms[0]) == "stroke" and draw(arms[1]) == "stroke" and len(st.strokes) == 3
    img = np.asarray(st.picture(1.5))
    assert img.shape == (H, W, 3)
    # The refusal picture is up (its red frame), then goes.
    assert (np.abs(img.astype(int) - (230, 70, 60)).max(axis=2) < 30).sum() > 200
    st.update(1.0 + 3.0)
    assert st.refusal == ""
    assert st.pointer("press", *centre(st.again_box), 5.0, "drawing") == "again" and not st.strokes
    # Untouched for the timeout: back to attract.
    st.update(5.0 + st.timeout + 0.1)
    assert not st.active
    # A finger down that never lifts (a touch screen that lost the release) closes it too.
    st.pointer("press", *centre(st.invite_box), 100.0, "attract")
    st.pointer("press", *centre(st.canvas), 101.0, "drawing")
    st.pointer("drag", centre(st.canvas)[0] + 20, centre(st.canvas)[1], 102.0, "drawing")
    assert st.update(102.0 + st.timeout - 1.0) and st.pen is not None
    assert not st.update(102.0 + st.timeout + 0.1)


def test_outlines_in_metres_keep_the_drawing_upright_and_the_canvas_a_metre_tall():
    st = DrawingStation(W, H)
    c = st.canvas
    m = st.metres(np.array([[c[0], c[1]], [c[2], c[3]], [0.5 * (c[0] + c[2]), 0.5 * (c[1] + c[3])]]))
    assert m[0, 1] == pytest.approx(1.0) and m[1, 1] == pytest.approx(0.0)  # the top is up
    assert m[0, 0] < 0 < m[1, 0]
    assert m[2] == pytest.approx([0.0, 0.5])


@pytest.mark.slow
def test_a_drawn_creature_joins_the_stage_is_chosen_and_comes_back_after_a_restart(tmp_path):
    k, cfg = draw_then_play(tmp_path)
    try:
        names = [s.name for s in k.stages]
        assert names == ["squid", "drawn-1"]
        drawn = k.stages[1].session
        assert drawn.next_tick == k.stages[0].session.next_tick  # in step with the others
        assert len(drawn.character.shapes()) == 1                 # the arms merged onto the body
        assert sum(n.startswith("part") for n in drawn.character.skeleton.names) >= 6
        assert k.snapshot()["drawing"]["made"] == 1
    finally:
        k.close()
    state = tmp_path / "state"
    events = [json.loads(line) for line in (state / "kiosk-state.jsonl").read_text().splitlines()]
    assert any(e["event"] == "drawn" and e["creature"] == "drawn-1" and e["parts"] == 3 for e in events)
    sel = [e for e in events if e["event"] == "select"]
    # Arms out: the two arms drawn, from the body between them.
    assert sel and sel[0]["creature"] == "drawn-1" and {n.split("_")[0] for n in sel[0]["part"]} == {"part1", "part2"}
    # The session log says how it was made: three sketch edits, body first.
    entries = [json.loads(line) for line in (state / "kiosk-sessions.jsonl").read_text().splitlines()]
    sketches = [e for e in entries if e["creature"] == "drawn-1" and e["do"] == "edit" and e.get("op") == "sketch"]
    assert [e["name"] for e in sketches] == ["body", "part1", "part2"]
    assert all(e["ok"] for e in sketches)
    # A restart the same day: the drawn creature is on the stage again.
    k2 = run_plan(cfg, [], seconds=1.0, draw=True, lazy=True)
    try:
        assert [s.name for s in k2.stages] == ["squid", "drawn-1"]
        assert k2.stages[1].session.character.skeleton.joint_count == drawn.character.skeleton.joint_count
    finally:
        k2.close()


@pytest.mark.slow
@pytest.mark.parametrize("longer", [-1, 1], ids=["left_arm_longer", "right_arm_longer"])
def test_arms_out_pick_the_two_arms_drawn_whichever_is_longer(tmp_path, longer):
    # Matching roots a creature at its joint nearest the middle: a drawing a little lopsided
    # one way or the other moves that joint from one side of the body to the other; the arms
    # must be there to pick either way, and the body is not a part to drive.
    k, _ = draw_then_play(tmp_path, longer, seconds=12.0)
    k.close()
    sel = [json.loads(line) for line in (tmp_path / "state" / "kiosk-state.jsonl").read_text().splitlines()]
    sel = [e for e in sel if e["event"] == "select"]
    assert sel and sel[0]["creature"] == "drawn-1"
    assert {n.split("_")[0] for n in sel[0]["part"]} == {"part1", "part2"}, sel[0]


@pytest.mark.slow
def test_the_drawn_folder_holds_only_the_creatures_on_the_stage_of_the_day(tmp_path, monkeypatch):
    drawn = tmp_path / "state" / "drawn"
    drawn.mkdir(parents=True)
    (drawn / "2020-01-01-1.animesh").write_text("{}")  # a drawing of another day
    cfg = kiosk_config(tmp_path / "state", screen={"width": W, "height": H}, draw={"enabled": True, "keep": 1},
                       creature=[{"target": "squid", "attract_stream": ""}])
    k = run_plan(cfg, [], seconds=0.5, draw=True, lazy=True)
    try:
        assert not list(drawn.iterdir())
        st = k.drawn.station
        body, arms = body_and_arms(st)
        outlines = [st.metres(s) for s in (body, *arms)]
        assert k.drawn.add(outlines, k.now) == "" and k.drawn.add(outlines[:2], k.now) == ""
        # keep = 1: the second drawing took the first one's place, on the stage and on disk.
        assert [s.name for s in k.stages] == ["squid", "drawn-2"]
        assert [f.name.rpartition("-")[2] for f in drawn.iterdir()] == ["2.animesh"]
        # Midnight: yesterday's drawing leaves the stage, and its file goes.
        monkeypatch.setattr(type(k.drawn), "_today", staticmethod(lambda: "2099-01-01"))
        k.drawn.update(k.now)
        assert [s.name for s in k.stages] == ["squid"] and not list(drawn.iterdir())
        k.draw_next()
        assert k.frame(1.0 / 30) == "attract" and k.display.frame is not None  # the squid alone
    finally:
        k.close()


@pytest.mark.slow
def test_with_recording_a_drawn_creature_plays_its_makers_take_for_the_day(tmp_path):
    k, cfg = draw_then_play(tmp_path, seconds=18.0, record=True, grace_seconds=1.0)
    try:
        drawn = k.stages[1]
        assert drawn.name == "drawn-1" and len(drawn.session.character.takes) == 1
        assert drawn.attract and drawn.session.timeline.playing  # back in attract mode, playing it
    finally:
        k.close()
    state = tmp_path / "state"
    assert not (state / "takes" / "drawn-1.animesh").exists()  # the take is in the drawing's own file
    k2 = run_plan(cfg, [], seconds=1.0, draw=True, lazy=True)
    try:
        again = k2.stages[1].session
        assert len(again.character.takes) == 1 and again.own_takes == 0
    finally:
        k2.close()


@pytest.mark.slow
def test_a_real_time_kiosk_makes_the_creature_off_the_frame_loop(tmp_path):
    cfg = kiosk_config(tmp_path / "state", screen={"width": W, "height": H}, draw={"enabled": True},
                       creature=[{"target": "squid", "attract_stream": ""}])
    k = run_plan(cfg, [], seconds=0.5, draw=True, lazy=True)
    try:
        st = k.drawn.station
        st.pointer("press", *centre(st.invite_box), k.now, "attract")
        body, arms = body_and_arms(st)
        for s in (body, *arms):
            for kind, x, y in drag(s):
                st.pointer(kind, x, y, k.now, "drawing")
        assert k.drawn.add([st.metres(s) for s in st.strokes], k.now, wait=False) == ""
        # While it is made: the drawing screen, sparkles on it, no input taken.
        assert st.making and k.director.update(k.now) == "drawing" and k.snapshot()["drawing"]["making"]
        assert st.pointer("press", *centre(st.again_box), k.now, "drawing") == "" and len(st.strokes) == 3
        assert np.asarray(st.picture(k.now)).shape == (H, W, 3)

        def placed():
            k.drawn.update(k.now)
            return len(k.stages) == 2
        assert wait_until(placed, timeout=120, step=0.05)
        assert k.stages[1].name == "drawn-1" and not st.active and k.director.update(k.now) == "attract"
    finally:
        k.close()


def test_a_days_log_replays_the_drawn_creature_to_the_same_poses(tmp_path):
    from animesh.app.kiosk.kiosk import Kiosk
    from animesh.app.kiosk.replay import read_session_log
    from animesh.app.kiosk.visitors import VisitPlan

    k, _ = draw_then_play(tmp_path / "a")
    want = {st.name: st.session.poses_sha256() for st in k.stages}
    ticks = k.stages[0].session.next_tick
    k.close()
    assert list(want) == ["squid", "drawn-1"]
    entries = read_session_log(tmp_path / "a" / "state" / "kiosk-sessions.jsonl")
    cfg = drawing_config(tmp_path / "b" / "state")
    plan = VisitPlan([child(1, 4.0, "wide", play=3.0)], [], 76.0)
    k2 = Kiosk(cfg, plan=plan, window=False, draw=False, status=False, watchdog=False, stderr=False, replay=entries)
    try:
        k2.run_simulated(16.0)
        assert k2.stages[0].session.next_tick == ticks
        got = {st.name: st.session.poses_sha256() for st in k2.stages}
        assert k2.director.done() and k2.director.mismatches == 0
        assert not (tmp_path / "b" / "state" / "drawn").exists()  # a replay writes no files
    finally:
        k2.close()
    assert got == want


def test_a_refused_drawing_stays_off_the_stage_in_the_replay_too(tmp_path):
    from animesh.app.kiosk.kiosk import Kiosk
    from animesh.app.kiosk.replay import read_session_log
    from animesh.app.kiosk.visitors import VisitPlan

    tried = []

    def on_frame(k):
        if k.now > 1.0 and not tried:
            st = k.drawn.station
            body, _ = body_and_arms(st)
            inner = ellipse(*body.mean(axis=0), 0.03 * H, 0.02 * H)  # wholly inside the body
            tried.append(k.drawn.add([st.metres(body), st.metres(inner)], k.now))
    k = run_plan(drawing_config(tmp_path / "a"), [], seconds=3.0, on_frame=on_frame, draw=True, lazy=True)
    names = [s.name for s in k.stages]
    k.close()
    assert tried and tried[0] and names == ["squid"]
    entries = read_session_log(tmp_path / "a" / "kiosk-sessions.jsonl")
    assert "drawn-1" in entries
    k2 = Kiosk(drawing_config(tmp_path / "b"), plan=VisitPlan([], [], 63.0), window=False, draw=False, status=False,
               watchdog=False, stderr=False, replay=entries)
    try:
        k2.run_simulated(3.0)
        assert [s.name for s in k2.stages] == ["squid"]
        assert k2.director.done() and k2.director.mismatches == 0
    finally:
        k2.close()
