"""The studio's timeline panel: play, record with a count-in, loop, a time to type; the selected
take's row (split it at the playhead, rename it) and the loop's in and out points; the ruler
(click or drag to scrub; zoom with the buttons or Ctrl+wheel, scroll with the wheel; its step
chosen so labels never overlap; the loop shown as a band, whose ends on the ruler's lower edge
drag the loop's points) and one lane per take (mute, solo, delete; drag the bar to move the
take in time, drag either end of it to trim the take)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from imgui_bundle import imgui

from animesh.app.demo_matching import branch_label
from animesh.app.studio.outliner import rename_field
from animesh.app.studio.panels import (
    LABEL_W,
    LANE_COLOR,
    LANE_H,
    LANE_MUTED,
    LANE_SELECTED,
    PLAYHEAD,
    REC_COLOR,
    RULER_H,
    begin_window,
    col32,
)

# ---------------------------------------------------------------------------- timeline
RULER_STEPS = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0)
MAX_ZOOM = 200.0
EDGE_PX = 6.0     # a press this close to a take bar's end drags that end (trims), or a loop point
LOOP_GRAB_PX = 8.0  # the ruler's lower edge, where the loop band is: a press there grabs its ends
LOOP_BAND = col32(90, 160, 255, 70)
LOOP_EDGE = col32(90, 160, 255)


def ruler_step(px_per_s: float, label_px: float) -> float:
    """The finest ruler step (seconds) whose ticks lie at least ``label_px`` apart: labels
    never overlap, whatever the zoom."""
    return next((s for s in RULER_STEPS if s * px_per_s >= label_px), RULER_STEPS[-1] * 10)


@dataclass
class TimelineView:
    """The part of the timeline the track shows: from ``start`` seconds, ``span`` seconds wide
    (``app.timeline_zoom`` ≥ 1 times narrower than the whole, scrolled to ``app.timeline_from``)."""

    start: float
    span: float

    @classmethod
    def of(cls, app, end: float) -> "TimelineView":
        span = end / max(app.timeline_zoom, 1.0)
        start = float(np.clip(app.timeline_from, 0.0, max(end - span, 0.0)))
        app.timeline_from = start
        return cls(start, span)

    def zoom_at(self, app, factor: float, t: float, end: float) -> None:
        """Zoom by ``factor`` keeping time ``t`` under the pointer."""
        z = float(np.clip(app.timeline_zoom * factor, 1.0, MAX_ZOOM))
        span = end / z
        frac = (t - self.start) / self.span if self.span > 0 else 0.0
        app.timeline_zoom, app.timeline_from = z, max(t - frac * span, 0.0)

    def scroll(self, app, seconds: float, end: float) -> None:
        app.timeline_from = float(np.clip(self.start + seconds, 0.0, max(end - self.span, 0.0)))


def zoom_row(app, end: float) -> None:
    """The zoom buttons: out, in (about the playhead), whole timeline."""
    ui, st = app.ui, app.studio
    view = TimelineView.of(app, end)
    imgui.same_line()
    if ui.button("-", "zoom_out"):
        view.zoom_at(app, 1 / 1.5, st.playhead, end)
    imgui.same_line()
    if ui.button("+", "zoom_in"):
        view.zoom_at(app, 1.5, st.playhead, end)
    imgui.same_line()
    if ui.button("Whole", "zoom_all"):
        app.timeline_zoom, app.timeline_from = 1.0, 0.0
    imgui.same_line()
    imgui.text(f"x{app.timeline_zoom:.1f}")


def take_row(app) -> None:
    """Split the selected take at the playhead, its name (type to rename), the loop's points."""
    st, ui = app.studio, app.ui
    if ui.button("Split at playhead (S)", "split"):
        st.split_take()
    imgui.same_line()
    names = [ln.name for ln in st.lanes()]
    if st.selected_take in names:
        imgui.text("take:")
        imgui.same_line()
        rename_field(app, "take_name", st.selected_take, st.rename_take, width=130)
        imgui.same_line()
    a, b = st.loop_points()
    imgui.text(f"loop {a:.2f}-{b:.2f} s")
    imgui.same_line()
    if ui.button("In (Ctrl+Home)", "loop_in"):
        st.set_loop(start=st.playhead)
    imgui.same_line()
    if ui.button("Out (Ctrl+End)", "loop_out"):
        st.set_loop(end=st.playhead)
    imgui.same_line()
    if ui.button("Whole loop", "loop_clear"):
        st.set_loop()


def timeline_panel(app, rect) -> None:
    st, ui = app.studio, app.ui
    tl = st.timeline
    if not begin_window("Takes and timeline", rect):
        imgui.end()
        return
    rec = st.timeline.recording
    if ui.button("Pause (Space)" if tl.playing else "Play (Space)", "play"):
        st.play_toggle()
    imgui.same_line()
    if ui.button("Stop recording (R)" if rec else "Record (R)", "record"):
        st.record()
    imgui.same_line()
    imgui.set_next_item_width(90)
    _, st.count_in_seconds = imgui.slider_float("count-in##ci", st.count_in_seconds, 0.0, 5.0, "%.1f s")
    ui.note("count_in")
    imgui.same_line()
    changed, v = ui.checkbox("loop (L)", "loop", tl.loop)
    if changed:
        st.loop_toggle()
    imgui.same_line()
    if ui.button("|<", "rewind"):
        st.seek(0.0)
    imgui.same_line()
    head = st.playhead
    imgui.text(f"{head:6.2f} s")
    if rec:
        imgui.same_line()
        imgui.text_colored((1, 0.3, 0.3, 1), "REC")
    elif st.count_in_left is not None:
        imgui.same_line()
        imgui.text_colored((1, 0.8, 0.2, 1), f"recording in {st.count_in_left:.1f} s")
    imgui.same_line()
    imgui.set_next_item_width(70)
    entered, app.goto_time = imgui.input_float(
        "##goto", app.goto_time, 0.0, 0.0, "%.2f",
        imgui.InputTextFlags_.enter_returns_true | imgui.InputTextFlags_.auto_select_all)
    ui.note("goto")
    imgui.same_line()
    if ui.button("Go", "goto_go") or entered:
        st.seek(max(float(app.goto_time), 0.0))
    lanes = st.lanes()
    end = max(st.character.timeline_end() if st.character else 0.0, head, 5.0) * 1.15
    zoom_row(app, end)
    if st.character is not None:
        take_row(app)
    x0, y0 = imgui.get_cursor_screen_pos()
    avail = imgui.get_content_region_avail()
    track_x0, track_w = x0 + LABEL_W, max(avail.x - LABEL_W - 4, 40)
    view = TimelineView.of(app, end)
    px_per_s = track_w / view.span
    origin = track_x0 - view.start * px_per_s  # where t = 0 would be
    app.timeline_map = (origin, px_per_s)
    dl = imgui.get_window_draw_list()
    # the ruler: click or drag to move the playhead; the wheel over the track scrolls, with Ctrl zooms
    imgui.set_cursor_screen_pos((track_x0, y0))
    imgui.invisible_button("##ruler", (track_w, RULER_H))
    ui.note("ruler")
    dl.add_rect_filled((track_x0, y0), (track_x0 + track_w, y0 + RULER_H), col32(40, 42, 50))
    dl.push_clip_rect((track_x0, y0), (track_x0 + track_w, y0 + RULER_H), True)
    step = ruler_step(px_per_s, imgui.calc_text_size(f"{view.start + view.span:.2f}").x + 10)
    k = math.floor(view.start / step)
    app.ruler_labels = []
    while k * step <= view.start + view.span + 1e-9:
        t = k * step
        x = origin + t * px_per_s
        label = f"{round(t, 6):g}"
        dl.add_line((x, y0 + RULER_H - 6), (x, y0 + RULER_H), col32(160, 160, 160))
        dl.add_text((x + 2, y0 + 1), col32(160, 160, 160), label)
        app.ruler_labels.append([label, round(x + 2, 1), round(x + 2 + imgui.calc_text_size(label).x, 1)])
        k += 1
    if st.character is not None:
        la, lb = st.loop_points()
        xa, xb = origin + la * px_per_s, origin + lb * px_per_s
        dl.add_rect_filled((xa, y0 + RULER_H - 6), (xb, y0 + RULER_H), LOOP_EDGE if tl.loop else LOOP_BAND)
        for x in (xa, xb):
            dl.add_line((x, y0), (x, y0 + RULER_H), LOOP_EDGE, 2.0)
        app.loop_marks = {"in": round(xa, 1), "out": round(xb, 1), "y": round(y0 + RULER_H - 3, 1)}
    dl.pop_clip_rect()
    mx, my = imgui.get_mouse_pos()
    if imgui.is_item_activated():
        # a press on the band's ends (the ruler's lower edge) drags a loop point, elsewhere scrubs
        marks = app.loop_marks if st.character is not None else {}
        app.loop_drag = next((k for k in ("out", "in") if k in marks and abs(mx - marks[k]) <= EDGE_PX
                              and my >= y0 + RULER_H - LOOP_GRAB_PX), None)
    mx_time = round(max((mx - origin) / px_per_s, 0.0), 3)
    if imgui.is_item_active() and app.loop_drag is not None:
        dl.add_line((mx, y0), (mx, y0 + RULER_H), LOOP_EDGE, 2.0)
    elif imgui.is_item_active() and not rec:
        if abs(mx_time - head) > 0.5 / px_per_s:
            st.seek(mx_time)
    if imgui.is_item_deactivated() and app.loop_drag is not None:
        st.set_loop(**{"start" if app.loop_drag == "in" else "end": mx_time})
        app.loop_drag = None
    vis0, vis1 = track_x0, track_x0 + track_w  # what the track shows, in window pixels
    track_x0 = origin  # the lanes below place bars by timeline time
    rows_y = y0 + RULER_H + 2
    app.lane_rects = {}
    for i, ln in enumerate(lanes):
        y = rows_y + i * (LANE_H + 2)
        imgui.set_cursor_screen_pos((x0, y))
        selected = st.selected_take == ln.name
        clicked, _ = imgui.selectable(f"{ln.name}{' (muted)' if ln.muted else ''}##lane{i}", selected, 0,
                                      (LABEL_W - 86, LANE_H))
        ui.note(f"lane_label_{i}")
        if clicked:
            st.selected_take = ln.name
        for j, (lab, act) in enumerate((("M", "mute"), ("S", "solo"), ("X", "delete"))):
            imgui.set_cursor_screen_pos((x0 + LABEL_W - 84 + 27 * j, y))
            if ui.button(lab if not (act == "mute" and ln.muted) else "m", f"lane_{act}_{i}", (25, LANE_H)):
                (st.mute if act == "mute" else st.solo if act == "solo" else st.delete_take)(ln.name)
        bx0 = track_x0 + ln.start * px_per_s
        bx1 = track_x0 + (ln.start + max(ln.duration, 1e-3)) * px_per_s
        # the bar's button covers only what the track shows of it (scrolled, it must not reach
        # over the lane's buttons on the left)
        cx0, cx1 = max(bx0, vis0), min(max(bx1, bx0 + 4), vis1)
        if cx1 - cx0 < 2:
            cx0, cx1 = vis1 - 2, vis1  # out of view: a sliver at the edge keeps the id alive
        imgui.set_cursor_screen_pos((cx0, y))
        imgui.invisible_button(f"##bar{i}", (cx1 - cx0, LANE_H))
        ui.note(f"lane_bar_{i}")
        shift = 0.0
        edges = bx1 - bx0 > 3 * EDGE_PX  # a bar this narrow only moves
        mx = imgui.get_mouse_pos().x
        if imgui.is_item_hovered() and edges and min(abs(mx - bx0), abs(mx - bx1)) <= EDGE_PX:
            imgui.set_mouse_cursor(imgui.MouseCursor_.resize_ew)
        if imgui.is_item_activated():
            st.selected_take = ln.name
            app.bar_edge = None
            if edges and abs(mx - bx0) <= EDGE_PX:
                app.bar_edge = "start"
            elif edges and abs(mx - bx1) <= EDGE_PX:
                app.bar_edge = "end"
        if imgui.is_item_active():
            shift = imgui.get_mouse_drag_delta(0).x
            app.last_drag_dx = shift
        if imgui.is_item_deactivated():
            dx = app.last_drag_dx
            if abs(dx) >= 3:
                if app.bar_edge == "start":
                    st.trim_take(ln.name, start=ln.start + dx / px_per_s)
                elif app.bar_edge == "end":
                    st.trim_take(ln.name, end=ln.start + ln.duration + dx / px_per_s)
                else:
                    st.shift_take(ln.name, dx / px_per_s)
            app.bar_edge = None
        # what the drag shows: the whole bar moved, or the end being dragged
        s0 = s1 = shift
        if imgui.is_item_active() and app.bar_edge == "start":
            s0, s1 = min(shift, bx1 - bx0 - 2), 0.0
        elif imgui.is_item_active() and app.bar_edge == "end":
            s0, s1 = 0.0, max(shift, bx0 - bx1 + 2)
        color = LANE_MUTED if ln.muted else LANE_COLOR
        dl.push_clip_rect((vis0, y), (vis1, y + LANE_H), True)
        dl.add_rect_filled((bx0 + s0, y + 2), (bx1 + s1, y + LANE_H - 2), color, 3.0)
        if selected:
            dl.add_rect((bx0 + s0, y + 1), (bx1 + s1, y + LANE_H - 1), LANE_SELECTED, 3.0, 2.0)
        dl.push_clip_rect((bx0 + s0, y), (bx1 + s1, y + LANE_H), True)
        dl.add_text((bx0 + s0 + 4, y + 4), col32(20, 20, 20), " + ".join(branch_label([p]) for p in ln.parts))
        dl.pop_clip_rect()
        dl.pop_clip_rect()
        app.lane_rects[ln.name] = [max(bx0, vis0), y + 2, min(bx1, vis1), y + LANE_H - 2]
    dl.push_clip_rect((vis0, y0), (vis1, rows_y + (len(lanes) + 1) * (LANE_H + 2)), True)
    if rec is not None:
        y = rows_y + len(lanes) * (LANE_H + 2)
        dl.add_rect_filled((track_x0 + rec.start_time * px_per_s, y + 2), (track_x0 + head * px_per_s, y + LANE_H - 2),
                           REC_COLOR, 3.0)
    ph = track_x0 + head * px_per_s
    dl.add_line((ph, y0), (ph, rows_y + (len(lanes) + 1) * (LANE_H + 2)), PLAYHEAD, 2.0)
    dl.pop_clip_rect()
    io = imgui.get_io()
    if io.mouse_wheel and imgui.is_window_hovered() and imgui.get_mouse_pos().x >= origin + view.start * px_per_s:
        if io.key_ctrl:
            view.zoom_at(app, 1.25 ** io.mouse_wheel, (imgui.get_mouse_pos().x - origin) / px_per_s, end)
        else:
            view.scroll(app, -io.mouse_wheel * 0.1 * view.span, end)
    imgui.set_cursor_screen_pos((x0, rows_y + (len(lanes) + 1) * (LANE_H + 2)))
    imgui.dummy((1, 1))
    imgui.end()


