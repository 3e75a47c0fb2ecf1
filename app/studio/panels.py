"""The studio's panels, drawn with Dear ImGui (imgui-bundle) every frame.

Each panel reads the Studio and calls its actions; nothing here changes the session any other
way. Widgets that tests click are drawn through :class:`Widgets`, which remembers where each
one is on screen (the status file lists them), so a test moves the real pointer there.

Layout (window pixels, from the top left): the menu bar; a left column (Source above, Edit
below), a right column (Matching, with the performer's live skeleton as an inset), the
timeline along the bottom, a status line under it; the viewport is the rectangle they leave.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from imgui_bundle import imgui

from animesh.app.demo_matching import branch_label
from animesh.app.studio import outliner
from animesh.app.studio.view import chain_through, pick_joint
from animesh.devices.routes import ROUTES
from animesh.systems.matching.runner_up import LABELS
from animesh.systems.matching.views import as_view

TOOLS = (("select", "Select / drag a part (Q)"), ("cut", "Cut at the click (C)"), ("insert", "Insert node (I)"),
         ("pose", "Pose by dragging (G)"), ("bind", "Bind by hand (B)"), ("paste", "Paste take onto chain (T)"),
         ("sketch", "Sketch a part (D)"))
FIXED = (imgui.WindowFlags_.no_move | imgui.WindowFlags_.no_resize | imgui.WindowFlags_.no_collapse
         | imgui.WindowFlags_.no_saved_settings)
LANE_H = 22.0
LABEL_W = 190.0
RULER_H = 18.0


def col32(r: int, g: int, b: int, a: int = 255) -> int:
    return (a << 24) | (b << 16) | (g << 8) | r


LANE_COLOR = col32(120, 200, 90)
LANE_MUTED = col32(90, 90, 96)
LANE_SELECTED = col32(250, 200, 60)
PLAYHEAD = col32(255, 70, 70)
REC_COLOR = col32(230, 40, 40)
SOURCE_BONE = col32(210, 210, 220)
PERFORMER_RGB = (40, 230, 255)  # the performer's bound chains in the inset; the audience caption's colour
SOURCE_HL = col32(*PERFORMER_RGB)
PICKED = col32(255, 150, 40)


@dataclass
class Layout:
    """Rectangles (x, y, w, h) in window pixels."""

    menu_h: float
    left: tuple
    right: tuple
    bottom: tuple
    status: tuple
    viewport: tuple

    @classmethod
    def of(cls, w: int, h: int, panels: bool = True, menu_h: float = 19.0) -> "Layout":
        status_h = 24.0
        if not panels:
            return cls(menu_h, (0, 0, 0, 0), (0, 0, 0, 0), (0, 0, 0, 0), (0, h - status_h, w, status_h),
                       (0, menu_h, w, max(h - menu_h - status_h, 8)))
        side = float(np.clip(0.22 * w, 230, 330))
        bottom_h = float(np.clip(0.25 * h, 140, 240))
        top = menu_h
        col_h = max(h - top - status_h - bottom_h, 60)
        return cls(menu_h, (0, top, side, col_h), (w - side, top, side, col_h),
                   (0, top + col_h, w, bottom_h), (0, h - status_h, w, status_h),
                   (side, top, max(w - 2 * side, 8), col_h))


class Widgets:
    """Buttons and fields that remember their screen rectangle under an id."""

    def __init__(self) -> None:
        self.rects: dict[str, list[float]] = {}

    def note(self, wid: str, visible_only: bool = False) -> None:
        """Remember where the last item is (``visible_only``: only if a scrolled list shows
        it, so a test never clicks where a row is hidden under another panel)."""
        if visible_only and not imgui.is_item_visible():
            return
        a, b = imgui.get_item_rect_min(), imgui.get_item_rect_max()
        self.rects[wid] = [round(a.x, 1), round(a.y, 1), round(b.x, 1), round(b.y, 1)]

    def button(self, label: str, wid: str, size=None) -> bool:
        hit = imgui.button(f"{label}##{wid}", size) if size is not None else imgui.button(f"{label}##{wid}")
        self.note(wid)
        return hit

    def small_button(self, label: str, wid: str, visible_only: bool = False) -> bool:
        hit = imgui.small_button(f"{label}###{wid}")
        self.note(wid, visible_only)
        return hit

    def checkbox(self, label: str, wid: str, value: bool) -> tuple[bool, bool]:
        changed, v = imgui.checkbox(f"{label}##{wid}", value)
        self.note(wid)
        return changed, v


def _tab(app, label: str, wid: str) -> bool:
    """A tab of a tab bar (its rectangle noted as ``wid``); True while it is the one shown."""
    shown = imgui.begin_tab_item(label)
    app.ui.note(wid)
    return bool(shown[0] if isinstance(shown, tuple) else shown)


def begin_window(title: str, rect, flags=0) -> bool:
    x, y, w, h = rect
    imgui.set_next_window_pos((x, y))
    imgui.set_next_window_size((w, h))
    expanded, _ = imgui.begin(title, None, FIXED | flags)
    return expanded


# ---------------------------------------------------------------------------- menu bar
def menu_bar(app) -> float:
    st = app.studio
    h = 19.0
    if imgui.begin_main_menu_bar():
        h = imgui.get_window_height()
        if imgui.begin_menu("File"):
            for label, short, action in (("Open...", "Ctrl+O", lambda: app.open_dialog("open")),
                                         ("Add shape or part...", "Ctrl+A", lambda: app.open_dialog("add")),
                                         ("Save", "Ctrl+S", app.save),
                                         ("Save as...", "Ctrl+Shift+S", lambda: app.open_dialog("save")),
                                         ("Export .glb / .bvh...", "Ctrl+E", lambda: app.open_dialog("export")),
                                         ("Recover autosave", "", app.recover),
                                         ("Quit", "Ctrl+Q", app.request_close)):
                if imgui.menu_item(label, short, False)[0]:
                    action()
            imgui.end_menu()
        if imgui.begin_menu("Edit"):
            if imgui.menu_item("Undo", "Ctrl+Z", False)[0]:
                st.undo()
            if imgui.menu_item("Redo", "Ctrl+Shift+Z", False)[0]:
                st.redo()
            imgui.end_menu()
        if imgui.begin_menu("View"):
            for label, short, action in (("Frame all", "F", st.frame_all), ("Suggested view", "V", st.suggested_view),
                                         ("Skeleton", "K", app.toggle_skeleton), ("Panels", "Tab", app.toggle_panels)):
                if imgui.menu_item(label, short, False)[0]:
                    action()
            imgui.end_menu()
        if imgui.begin_menu("Help"):
            if imgui.menu_item("Keys", "F1", app.show_help)[0]:
                app.show_help = not app.show_help
            imgui.end_menu()
        imgui.same_line(imgui.get_window_width() - 330)
        imgui.text(f"{app.fps:5.1f} fps  frame {app.frame_ms:5.1f} ms  tick {st.session.next_tick}")
        imgui.end_main_menu_bar()
    return h


# ---------------------------------------------------------------------------- source
def source_panel(app, rect) -> None:
    if begin_window("Source", rect):
        if imgui.begin_tab_bar("##source_tabs"):
            if _tab(app, "Source", "tab_source"):
                _source_panel_body(app)
                imgui.end_tab_item()
            if _tab(app, "Outliner", "tab_outliner"):
                outliner.outliner_body(app)
                imgui.end_tab_item()
            imgui.end_tab_bar()
    imgui.end()


def _source_panel_body(app) -> None:
    st, ui = app.studio, app.ui
    s = st.source_status()
    state = s["state"]
    color = {"live": (0.4, 0.9, 0.4, 1), "stalled": (1, 0.8, 0.2, 1), "lost": (1, 0.35, 0.3, 1),
             "connecting": (0.6, 0.8, 1, 1)}.get(state, (0.7, 0.7, 0.7, 1))
    imgui.text(f"route: {s['route'] or '-'}")
    imgui.text_colored(color, f"state: {state}")
    if s.get("reason"):
        imgui.same_line()
        imgui.text(f"({s['reason']})")
    if state != "none":
        imgui.text(f"{app.source_fps:5.1f} fps  frames {s['frames']}  drops {s['dropped']}  faults {s['faults']}")
        if s.get("last_fault"):
            imgui.text_wrapped(f"last fault: {s['last_fault']}")
    _, app.stream_text = imgui.input_text("##stream", app.stream_text)
    ui.note("stream_field")
    imgui.same_line()
    if ui.button("Stream", "connect_stream"):
        st.connect_stream(app.stream_text.strip(), loop=app.stream_loop)
    _, app.stream_loop = imgui.checkbox("loop the stream", app.stream_loop)
    names = list(ROUTES)
    imgui.set_next_item_width(110)
    changed, app.route_index = imgui.combo("##route", app.route_index, names)
    if changed:
        app.device_text = names[app.route_index] + (":" if ROUTES[names[app.route_index]].takes_argument else "")
    imgui.same_line()
    imgui.set_next_item_width(max(imgui.get_content_region_avail().x - 60, 40))
    _, app.device_text = imgui.input_text("##device", app.device_text)
    ui.note("device_field")
    imgui.same_line()
    if ui.button("Device", "connect_device"):
        st.connect_device(app.device_text.strip())
    if ui.button("Reconnect", "reconnect"):
        st.reconnect()
    src = st.session.source
    if src is not None and imgui.collapsing_header("Joints that take part"):
        sk = src.topology.skeleton
        chosen = set(st.source_joints or sk.names)
        for n in sk.names:
            changed, on = imgui.checkbox(n, n in chosen)
            if changed:
                chosen = (chosen | {n}) if on else (chosen - {n})
                st.source_joints = [m for m in sk.names if m in chosen]
        if ui.button("Use these (match again)", "apply_joints"):
            st.match()


# ---------------------------------------------------------------------------- matching
def _inset(app, size) -> None:
    """The performer's live skeleton as the matching sees it (mirrored when it mirrors), the
    paired branches highlighted; a click picks a source chain for a manual binding."""
    st, ui = app.studio, app.ui
    x0, y0 = imgui.get_cursor_screen_pos()
    w, h = size
    dl = imgui.get_window_draw_list()
    dl.add_rect_filled((x0, y0), (x0 + w, y0 + h), col32(20, 22, 28))
    clicked = imgui.invisible_button("##inset", (w, h))
    ui.note("inset")
    pose = st.source_pose()
    src = st.session.source
    if pose is None or src is None:
        dl.add_text((x0 + 8, y0 + 8), col32(160, 160, 160), "performer: no frame yet")
        return
    mstate = st.matching
    # the performer as matching sees them: from the source's own view when it has one (a Leap
    # hand from above), else through the viewport's camera
    view = (mstate.source_view or mstate.view) if mstate is not None else as_view(st.view.view())
    xy = pose @ view.matrix().T
    if mstate is None or mstate.mirror:
        xy[:, 0] = -xy[:, 0]
    lo, hi = xy.min(0), xy.max(0)
    scale = 0.85 * min(w / max(hi[0] - lo[0], 1e-6), h / max(hi[1] - lo[1], 1e-6))
    centre = 0.5 * (lo + hi)
    scr = np.stack([x0 + w / 2 + (xy[:, 0] - centre[0]) * scale, y0 + h / 2 - (xy[:, 1] - centre[1]) * scale], 1)
    par = src.topology.skeleton.parent
    hl = set(st.source_highlight())
    picked = set(src.topology.skeleton.index(n) for n in (st.bind_source or []))
    for j, p in enumerate(par):
        if p >= 0:
            c = PICKED if (j in picked and p in picked) else SOURCE_HL if (j in hl and p in hl) else SOURCE_BONE
            dl.add_line(tuple(scr[p]), tuple(scr[j]), c, 3.0 if c != SOURCE_BONE else 1.5)
    app.inset_screen = scr
    if clicked:
        mx, my = imgui.get_mouse_pos()
        j = pick_joint(scr, np.ones(len(scr), bool), mx, my, radius=14)
        if j is not None:
            sk = src.topology.skeleton
            st.pick_bind_source([sk.names[i] for i in chain_through(sk.parent, j)])


def matching_panel(app, rect) -> None:
    st, ui = app.studio, app.ui
    if begin_window("Matching", rect):
        avail = imgui.get_content_region_avail()
        _inset(app, (avail.x, min(150.0, 0.35 * rect[3])))
        mstate = st.matching
        on = mstate is not None and mstate.active
        if ui.button("Match", "match"):
            st.match()
        imgui.same_line()
        if ui.button("<", "prev"):
            st.cycle(-1)
        imgui.same_line()
        if ui.button(">", "next"):
            st.cycle(1)
        imgui.same_line()
        if ui.button("Select", "select"):
            st.select()
        imgui.same_line()
        if ui.button("Release", "release"):
            st.release()
        changed, v = ui.checkbox("extend to a leaf (E)", "extend", st.extend)
        if changed:
            st.extend = v
        imgui.same_line()
        changed, v = ui.checkbox("flip y (Y)", "flip_y", st.flip_y)
        if changed:
            st.set_flip_y(v)
        _root_motion_row(app)
        if ui.button("Suggested view (V)", "suggest_view"):
            st.suggested_view()
        imgui.same_line()
        changed, v = ui.checkbox("dwell selects", "dwell", st.dwell_on)
        if changed:
            st.dwell_on = v
        if st.dwell_on:
            imgui.same_line()
            imgui.set_next_item_width(80)
            _, st.dwell_seconds = imgui.slider_float("s##dwell_s", st.dwell_seconds, 0.5, 5.0, "%.1f")
            imgui.progress_bar(st.dwell_progress, (-1, 4))
        imgui.text("matching: on" if on else "matching: off")
        cands = st.candidates()
        current = cands[mstate.cursor]["key"] if on and cands and mstate.cursor < len(cands) else None
        # The rows hold their order (app.studio.candidates) and, while the pointer is over the
        # list or a row is held, do not change at all; a click picks the candidate its row
        # showed. Each row's ImGui id is its row number alone ("###"), so a score that changes
        # in the label while the button is held does not make it another button.
        shown = st.shown.update(cands)
        app.shown_candidates = shown
        if imgui.begin_child("##candidates", (0, max(imgui.get_content_region_avail().y - 96, 60))):
            a, b = imgui.get_window_pos(), imgui.get_window_size()
            over = imgui.is_mouse_hovering_rect((a.x, a.y), (a.x + b.x, a.y + b.y), False)
            held = False
            for k, c in enumerate(shown):
                label = (f"{k + 1}. {c['score']:.3f}  level {c['level']}  "
                         + " + ".join(branch_label(t) for t in c["targets"])
                         + ("" if c["bindable"] else "  (runs up the skeleton: cannot bind)")
                         + (f"  ({LABELS[c['runner_up']]})" if c.get("runner_up") else ""))
                clicked, _ = imgui.selectable(f"{label}###cand{k}", c["key"] == current)
                ui.note(f"candidate_{k}")
                held = held or imgui.is_item_active()
                if clicked:
                    st.cycle_to_key(c["key"])
                if imgui.is_item_hovered():
                    imgui.set_tooltip("\n".join(f"{s[0]}..{s[-1]}  ->  {t[0]}..{t[-1]}"
                                                 for s, t in zip(c["sources"], c["targets"])))
                    if imgui.is_mouse_double_clicked(0):
                        st.select()
            st.shown.frozen = over or held
            app.candidates_hovered = st.shown.frozen
        else:
            st.shown.frozen = app.candidates_hovered = False
        imgui.end_child()
        imgui.separator_text("bind by hand (B)")
        imgui.text_wrapped(f"source: {' '.join(st.bind_source) if st.bind_source else 'click a chain in the inset'}")
        last = f"  last {st.bind_pairs[-1][:60]}" if st.bind_pairs else ""
        imgui.text_wrapped(f"pairs: {len(st.bind_pairs)}{last}")
        if ui.button("Bind pairs", "bind"):
            st.bind_now()
        imgui.same_line()
        if ui.button("Clear", "bind_clear"):
            st.bind_pairs.clear()
            st.bind_source = st.bind_target = None
    imgui.end()


def _root_motion_row(app) -> None:
    """Root motion off / scale / copy (the live link takes it at once), and the symmetry button:
    the chains symmetric to the live chain through the selected joint follow it."""
    st, ui = app.studio, app.ui
    imgui.text("root motion")
    for mode in ("off", "scale", "copy"):
        imgui.same_line()
        if imgui.radio_button(f"{mode}##rm_{mode}", st.root_motion == mode) and st.root_motion != mode:
            st.set_root_motion(mode)
        ui.note(f"rm_{mode}")
    if ui.button("Symmetry", "symmetry"):
        st.follow_symmetric(st.selected_joint)
    imgui.same_line()
    imgui.set_next_item_width(90)
    _, st.symmetry_phase = imgui.slider_float("phase s##sym_phase", st.symmetry_phase, 0.0, 1.0, "%.2f")


# ---------------------------------------------------------------------------- edit and files
def edit_panel(app, rect) -> None:
    if begin_window("Edit", rect):
        if imgui.begin_tab_bar("##edit_tabs"):
            if _tab(app, "Edit", "tab_edit"):
                _edit_panel_body(app)
                imgui.end_tab_item()
            if _tab(app, "History", "tab_history"):
                outliner.history_body(app)
                imgui.end_tab_item()
            imgui.end_tab_bar()
    imgui.end()


def _edit_panel_body(app) -> None:
    st, ui = app.studio, app.ui
    for wid, label in (("open", "Open"), ("add", "Add"), ("save", "Save"), ("save_as", "Save as"),
                       ("export", "Export")):
        if ui.button(label, wid):
            app.file_button(wid)
        imgui.same_line()
    imgui.new_line()
    for name, label in TOOLS:
        clicked, _ = imgui.selectable(f"{label}##tool_{name}", st.tool == name)
        ui.note(f"tool_{name}")
        if clicked:
            app.set_tool(name)
    sel = st.selected_joint
    imgui.separator()
    imgui.text(f"selected: {sel or '-'}")
    if ui.button("Copy part", "copy_part") and sel:
        st.copy_part(sel)
    imgui.same_line()
    if ui.button("Delete part", "delete_part") and sel:
        st.delete_part(sel)
    imgui.same_line()
    if ui.button("Remove node", "remove_node") and sel:
        st.remove_node(sel)
    if ui.button("Mirror part", "mirror_part") and sel:
        st.mirror_part(sel)
    if ui.button("Undo", "undo"):
        st.undo()
    imgui.same_line()
    if ui.button("Redo", "redo"):
        st.redo()
    imgui.same_line()
    changed, v = ui.checkbox("skeleton (K)", "skeleton", st.show_skeleton)
    if changed:
        st.show_skeleton = v
    if ui.button("Frame all (F)", "frame_all"):
        st.frame_all()
    ch = st.character
    if ch is not None:
        shapes = ch.shapes()
        imgui.text(f"{ch.skeleton.joint_count} joints, {len(shapes)} shape(s), {len(ch.takes)} take(s)")


# ---------------------------------------------------------------------------- status line, help
def status_line(app, rect) -> None:
    st = app.studio
    x, y, w, h = rect
    imgui.set_next_window_pos((x, y))
    imgui.set_next_window_size((w, h))
    imgui.begin("##status", None, FIXED | imgui.WindowFlags_.no_title_bar | imgui.WindowFlags_.no_scrollbar)
    imgui.text(f"[{st.tool}]")
    imgui.same_line()
    if st.message_ok:
        imgui.text(st.message)
    else:
        imgui.text_colored((1.0, 0.45, 0.4, 1.0), st.message)
    imgui.end()
