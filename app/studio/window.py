"""The studio's window and its frame loop.

One pyglet window (made by our Renderer, which draws the 3-D viewport offscreen), Dear ImGui
for the panels (imgui-bundle's pyglet backend, drawing with PyOpenGL into the same context).
Each frame: handle the window's events (keys and clicks become Studio actions at once, between
ticks), run the ticks the wall clock says are due (120 a second whatever the frame rate),
build the panels, draw the character into the viewport rectangle, the panels over it, flip.

With ``status`` the window writes a JSON status file (about ten times a second, and after every
command): what it shows, where its widgets and the character's joints are on screen, the
matching candidates, the takes. Tests and the benchmark read it to know where to click and
when something happened; the clicks themselves are real X events.
"""
from __future__ import annotations

import os
import time
import traceback

import numpy as np
from imgui_bundle import imgui

from animesh.app.audience.publish import source_performer
from animesh.app.camera_control import CameraControl
from animesh.app.studio import dialogs, display, panels, timeline
from animesh.app.studio.controller import ERRORS_NAME, Studio
from animesh.app.studio.files import FileDialog
from animesh.app.studio.interact import Interaction
from animesh.app.studio.status import bench_report, window_status
from animesh.devices.routes import open_route
from animesh.engine.errors import UserError
from animesh.engine.fileio import write_json
from animesh.systems.layout import skinned_mesh
from animesh.systems.render.lod import MeshLevels
from animesh.systems.render.renderer import Renderer

SOFTWARE_GL = ("llvmpipe", "softpipe", "swrast")
STATUS_SECONDS = 0.1
OVERLAY_SCALE = 0.6
COUNT_IN = panels.col32(255, 214, 60)       # the count-in's digits, over everything
COUNT_IN_EDGE = panels.col32(20, 20, 24)    # and their outline


def col32(r, g, b, a=255) -> int:
    return panels.col32(r, g, b, a)


class StudioWindow(Interaction):
    """The window around a Studio. ``size`` (w, h) of the window; ``msaa`` samples per pixel of
    the viewport (None: none on a software rasterizer, 4 otherwise); ``fps`` caps the frame
    rate (0: as fast as it goes); ``status`` a JSON file to keep up to date; ``camera_device``
    a route (spacemouse, hid:…) that orbits and zooms the camera; ``bench`` seconds to run
    before closing by itself, writing frame times to ``bench_out``; ``lod`` draws a decimated
    mesh when the character is small on screen (systems.render.lod)."""

    def __init__(self, studio: Studio, size=(1280, 720), msaa: int | None = None, fps: float = 60.0,
                 status: str | None = None, camera_device: str | None = None, bench: float | None = None,
                 bench_out: str | None = None, lod: bool = True) -> None:
        self.studio = studio
        self.audience = None  # app.audience.publish.Audience (--audience): browsers watching
        w, h = int(size[0]), int(size[1])
        self.renderer = Renderer(w, h, headless=False)
        if self.renderer.backend != "window":
            raise UserError(f"the studio needs a display with OpenGL 3.3: {self.renderer.why_not}")
        self.renderer.open_window(studio.title)
        self.window = self.renderer.window
        gl_name = self.renderer.gl_info().get("renderer", "").lower()
        self.msaa = (0 if any(s in gl_name for s in SOFTWARE_GL) else 4) if msaa is None else int(msaa)
        from imgui_bundle.python_backends import pyglet_backend
        imgui.create_context()
        io = imgui.get_io()
        io.set_ini_filename("")
        # A panel that fails half-way (a bug) leaves windows open: ImGui closes them itself
        # instead of asserting, and the one-line error shows in the status line.
        io.config_error_recovery_enable_assert = False
        io.config_error_recovery_enable_tooltip = False
        imgui.style_colors_dark()
        self.impl = pyglet_backend.create_renderer(self.window)
        self.window.push_handlers(self.on_key_press, self.on_key_release, self.on_mouse_press, self.on_mouse_release,
                                  self.on_mouse_drag, self.on_mouse_scroll, self.on_close)
        self.ui = panels.Widgets()
        self.fps_cap = float(fps)
        self.status_path = status
        self.camera = CameraControl(open_route(camera_device)) if camera_device else None
        self.bench_seconds, self.bench_out = bench, bench_out
        self.quit = False
        self.asking_close = False
        self.dialog: FileDialog | None = None
        self.show_help = False
        self.show_panels = True
        self.stream_text = "walk"
        self.stream_loop = True
        self.device_text = "osceleton"
        self.route_index = 0
        self.layout = panels.Layout.of(w, h)
        self.screen: np.ndarray | None = None
        self.visible: np.ndarray | None = None
        self.inset_screen = None
        self.timeline_map = (0.0, 1.0)
        self.lane_rects: dict = {}
        self.paint = display.PartPaint()
        self.lod = bool(lod)
        self._lod_skin = self._lod_levels = None
        self.drawn_vertices = 0
        self.history_seen = -1
        self.timeline_zoom, self.timeline_from = 1.0, 0.0  # the timeline's zoom and scroll
        self.goto_time = 0.0
        self.rename_text: dict[str, str] = {}  # what each rename field holds, and for which name
        self.rename_for: dict[str, str] = {}
        self.bar_edge: str | None = None  # the take bar's edge being dragged (trim): "start", "end"
        self.loop_marks: dict = {}  # where the loop's points are on the ruler (window pixels)
        self.loop_drag: str | None = None  # the loop point being dragged: "in", "out"
        self.outliner_shown: str | None = None  # the selected joint the outliner last scrolled to
        self.shown_candidates: list | None = None
        self.candidates_hovered = False
        self.last_drag_dx = 0.0
        self.frames = 0
        self.frame_times: list[float] = []
        self.work: dict[str, list[float]] = {k: [] for k in ("ticks", "ui", "render", "imgui", "flip")}
        self.fps = 0.0
        self.frame_ms = 0.0
        self.source_fps = 0.0
        self._src_frames = (0.0, 0)
        self._input: tuple[str, float] | None = None
        self.last_input: dict | None = None
        self.inputs: list[dict] = []
        self._last_status = 0.0
        self._last_entries = -1
        self._title = ""

    # ------------------------------------------------------------------ pyglet events
    @property
    def window_size(self) -> tuple[int, int]:
        return self.window.get_size()

    def _note_input(self, kind: str) -> None:
        if self._input is None:
            self._input = (kind, time.monotonic())

    # The ImGui backend's own handlers sit under these on the window's handler stack and see
    # every event after them (these return None), except Escape and closing, which the studio
    # keeps from pyglet's defaults (Escape would close the window).
    def on_key_press(self, symbol, mods):
        from pyglet.window import key
        self._note_input(f"key {key.symbol_string(symbol)}")
        now = time.monotonic()
        if symbol == key.ESCAPE:
            self.impl.on_key_press(symbol, mods)
            self.drag = None
            self.dialog = None
            self.asking_close = False
            if self.studio.count_in_end is not None:
                self.studio.record()
            return True
        if self.dialog is not None or self.asking_close or imgui.get_io().want_text_input:
            return None
        if symbol in (key.PAGEDOWN, key.F8) and not mods & key.MOD_CTRL:
            self.studio.pedal_down(now)
            return None
        self._guard(lambda: self.shortcut(symbol, mods, now))
        return None

    def on_key_release(self, symbol, mods):
        from pyglet.window import key
        if symbol in (key.PAGEDOWN, key.F8):
            self._guard(lambda: self.studio.pedal_up(time.monotonic()))

    def on_mouse_press(self, x, y, button, mods):
        self._note_input("mouse press")
        if imgui.get_io().want_capture_mouse or self.dialog is not None or self.asking_close:
            return
        px, py, inside = self.to_viewport(x, y)
        if inside:
            self._guard(lambda: self.viewport_press(px, py, button, mods))

    def on_mouse_drag(self, x, y, dx, dy, buttons, mods):
        if self.drag is not None:
            px, py, _ = self.to_viewport(x, y)
            self._guard(lambda: self.viewport_motion(px, py, dx, -dy))

    def on_mouse_release(self, x, y, button, mods):
        self._note_input("mouse release")
        if self.drag is not None and self.drag.button == button:
            px, py, _ = self.to_viewport(x, y)
            self._guard(lambda: self.viewport_release(px, py))

    def on_mouse_scroll(self, x, y, sx, sy):
        if imgui.get_io().want_capture_mouse:
            return
        _, _, inside = self.to_viewport(x, y)
        if inside:
            self.viewport_scroll(sy, time.monotonic())

    def on_close(self):
        self.request_close()
        return True

    def _guard(self, fn):
        """Run a UI action; a bug in it shows one line in the window (details in a file)."""
        try:
            return fn()
        except UserError as e:
            self.studio.message, self.studio.message_ok = str(e), False
        except Exception as e:
            self.studio.internal_errors += 1
            with open(os.path.join(self.studio.out, ERRORS_NAME), "a") as f:
                f.write(traceback.format_exc() + "\n")
            self.studio.message = f"internal error: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
            self.studio.message_ok = False
        return None

    # ------------------------------------------------------------------ actions the panels call
    def open_dialog(self, kind: str, then_quit: bool = False) -> None:
        st = self.studio
        cwd = os.getcwd() + os.sep
        name = (st.character.name if st.character is not None else "project").replace(os.sep, "_")
        path = {"open": cwd, "add": cwd, "save": st.project_path or os.path.join(os.getcwd(), f"{name}.animesh"),
                "export": os.path.join(os.getcwd(), f"{name}.glb")}[kind]
        self.dialog = FileDialog(kind, path=path, then_quit=then_quit)

    def file_button(self, wid: str) -> None:
        if wid == "save":
            self.save()
        else:
            self.open_dialog({"save_as": "save"}.get(wid, wid))

    def finish_dialog(self) -> bool:
        """The dialog's OK: True when it did what it was for (it closes), else its error shows."""
        d, st = self.dialog, self.studio
        path = os.path.expanduser(d.path.strip())
        if not path or os.path.isdir(path):
            d.error = "choose a file (type its path, or pick it below)"
            return False
        if d.kind == "save" and not path.lower().endswith(".animesh"):
            path += ".animesh"
        entry = {"open": lambda: st.open(path), "add": lambda: st.add(path, d.part.strip() or None),
                 "save": lambda: st.save(path), "export": lambda: st.export(path)}[d.kind]()
        if entry is None or not entry["ok"]:
            d.error = st.message
            return False
        self.dialog = None
        if d.then_quit:
            self.quit = True
        return True

    def save(self, then_quit: bool = False) -> None:
        if self.studio.project_path:
            entry = self.studio.save()
            if entry is not None and entry["ok"] and then_quit:
                self.quit = True
        else:
            self.open_dialog("save", then_quit=then_quit)

    def recover(self) -> None:
        path = os.path.join(self.studio.out, "autosave.animesh")
        if os.path.isfile(path):
            self.studio.open(path)
        else:
            self.studio.message, self.studio.message_ok = f"recover: no autosave in {self.studio.out}", False

    def request_close(self) -> None:
        if self.studio.dirty:
            self.asking_close = True
        else:
            self.quit = True

    def toggle_skeleton(self) -> None:
        self.studio.show_skeleton = not self.studio.show_skeleton

    def toggle_panels(self) -> None:
        self.show_panels = not self.show_panels

    # ------------------------------------------------------------------ the frame
    def run(self) -> int:
        start = time.monotonic()
        try:
            while not self.quit:
                t0 = time.perf_counter()
                self.frame()
                if self.bench_seconds is not None and time.monotonic() - start >= self.bench_seconds:
                    break
                if self.fps_cap > 0:
                    spare = 1.0 / self.fps_cap - (time.perf_counter() - t0)
                    if spare > 0:
                        time.sleep(spare)
        finally:
            self.close()
        return 0

    def frame(self) -> None:
        st = self.studio
        t0 = time.perf_counter()
        self.window.dispatch_events()
        now = time.monotonic()
        st.pedal_poll(now)
        if self.camera is not None:
            self._camera_device(now)
        self.settle(now)
        self._guard(lambda: st.advance(now))
        t1 = time.perf_counter()
        w, h = self.window_size
        st.aspect = max(self.layout.viewport[2], 1) / max(self.layout.viewport[3], 1)
        self.impl.process_inputs()
        imgui.new_frame()
        self._panels()
        self._prepare_view()
        if self.audience is not None:  # the browsers see this frame's pose through this camera
            self.audience.publish(st.session, camera=self.cam,
                                  performer=source_performer(st.session, panels.PERFORMER_RGB))
        self._guard(self._overlays)
        imgui.render()
        t2 = time.perf_counter()
        self._render_viewport()
        t3 = time.perf_counter()
        self.impl.render(imgui.get_draw_data())
        t4 = time.perf_counter()
        if st.title != self._title:
            self._title = st.title
            self.window.set_caption(self._title)
        self.window.flip()
        t5 = time.perf_counter()
        self.frames += 1
        for k, v in zip(self.work, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)):
            self.work[k].append(v)
        self.frame_times.append(t5 - t0)
        if self._input is not None:
            kind, at = self._input
            self.last_input = {"kind": kind, "received": at, "shown": time.monotonic(), "frame": self.frames}
            self.inputs.append(self.last_input)
            self._input = None
        self._rates(now)
        if self.status_path and (now - self._last_status >= STATUS_SECONDS
                                 or len(st.session.entries) != self._last_entries):
            self._last_status = now
            self._last_entries = len(st.session.entries)
            self.write_status()

    def _rates(self, now: float) -> None:
        recent = self.frame_times[-30:]
        if recent:
            self.frame_ms = 1e3 * float(np.median(recent))
        if len(self.frame_times) >= 2 and self.frames % 15 == 0:
            self.fps = 1e3 / max(self.frame_ms, 1e-3)
        src = self.studio.session.source
        t_last, n_last = self._src_frames
        if src is not None and now - t_last >= 1.0:
            n = int(src.status.frames)
            self.source_fps = (n - n_last) / (now - t_last) if t_last > 0 and n >= n_last else 0.0
            self._src_frames = (now, n)

    def _camera_device(self, now: float) -> None:
        st = self.studio
        vw, vh = self.layout.viewport[2], self.layout.viewport[3]
        before = st.view.camera(vw / vh)
        dt = min(max(now - getattr(self, "_cam_t", now), 0.0), 0.1)
        self._cam_t = now
        after = self.camera.update(before, dt, now)
        if after is not before:
            st.view.set_camera(after)
            self._settle_at = now

    def _panels(self) -> None:
        self.ui.rects = {}  # only what this frame shows
        w, h = self.window_size
        menu_h = panels.menu_bar(self)
        self.layout = panels.Layout.of(w, h, self.show_panels, menu_h)
        L = self.layout
        todo = []
        if self.show_panels:
            half = L.left[3] * 0.45
            todo = [lambda: panels.source_panel(self, (L.left[0], L.left[1], L.left[2], half)),
                    lambda: panels.edit_panel(self, (L.left[0], L.left[1] + half, L.left[2], L.left[3] - half)),
                    lambda: panels.matching_panel(self, L.right), lambda: timeline.timeline_panel(self, L.bottom)]
        for draw in todo + [lambda: panels.status_line(self, L.status), lambda: dialogs.help_window(self),
                            lambda: dialogs.file_dialog(self), lambda: dialogs.unsaved_dialog(self)]:
            self._guard(draw)

    # ------------------------------------------------------------------ the viewport
    def _prepare_view(self) -> None:
        """This frame's camera and the character's joints on screen (render pixels)."""
        st = self.studio
        vx, vy, vw, vh = (int(round(v)) for v in self.layout.viewport)
        vw, vh = max(vw, 8), max(vh, 8)
        self.renderer.resize(vw, vh, self.msaa)
        self.cam = st.view.camera(vw / vh)
        jp = st.joint_positions()
        if jp is None:
            self.screen = self.visible = None
            return
        scr = self.cam.project(jp, vw, vh)
        self.visible = np.all(np.isfinite(scr), axis=1)
        hidden = self.hidden_joints()
        if len(hidden):
            self.visible[hidden] = False  # a hidden part cannot be picked in the viewport
        self.screen = np.nan_to_num(scr)
        self.joints_world = jp

    def _render_viewport(self) -> None:
        from pyglet import gl
        st = self.studio
        ch = st.character
        vx, vy, vw, vh = (int(round(v)) for v in self.layout.viewport)
        hidden = self.hidden_joints()
        if ch is not None and ch.skin is not None and ch.skin.vertex_count:
            v, n = skinned_mesh(st.session.world, st.session.ce)
            level = self._lod_level(ch.skin)
            tris, colors = self.paint.paint(ch.skin, ch.skeleton.joint_count, self.part_tints(), hidden, level)
            if level is not None:  # the kept vertices' own skinned rows: the same weights as the full mesh
                v, n = v[level.keep], n[level.keep]
            self.drawn_vertices = len(v)
        else:
            v = n = np.zeros((0, 3), np.float32)
            tris, colors = np.zeros((0, 3), np.int32), None
        hl = st.highlight() if ch is not None else []
        pos = par = None
        if ch is not None:
            shown = [j for j in range(ch.skeleton.joint_count) if j not in set(hidden.tolist())] \
                if st.show_skeleton else [j for j in hl if j not in set(hidden.tolist())]
            if st.show_skeleton and not len(hidden):
                pos, par = self.joints_world, ch.skeleton.parent
            elif shown:
                keep = {j: k for k, j in enumerate(shown)}
                pos = self.joints_world[shown]
                par = np.array([keep.get(int(ch.skeleton.parent[j]), -1) for j in shown], np.int16)
                hl = [keep[j] for j in hl if j in keep]
        self.renderer.render(v, n, tris, pos, par, self.cam, colors=colors, highlight_joints=hl, readback=False,
                             overlay_scale=OVERLAY_SCALE)
        self.window.switch_to()
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)
        fw, fh = self.window.get_framebuffer_size()
        gl.glViewport(0, 0, fw, fh)
        gl.glClearColor(0.07, 0.08, 0.11, 1.0)
        gl.glClear(gl.GL_COLOR_BUFFER_BIT)
        self.renderer.blit((vx, vy, vw, vh))

    def _lod_level(self, skin):
        """The level of detail for the character's size on screen (its joints' box, a margin
        around it), or None for the full mesh (or with ``lod`` off)."""
        if not self.lod or self.screen is None or self.visible is None or not self.visible.any():
            return None
        if self._lod_skin is not skin:
            self._lod_skin, self._lod_levels = skin, MeshLevels(skin.rest_vertices, skin.triangles)
        pts = self.screen[self.visible]
        w, h = np.ptp(pts, axis=0) * 1.3 + 20.0
        vw, vh = self.layout.viewport[2], self.layout.viewport[3]
        return self._lod_levels.choose(min(w, vw) * min(h, vh))

    def hidden_joints(self) -> np.ndarray:
        """(H,) int64 joints of the parts hidden in the outliner."""
        st = self.studio
        return np.asarray(sorted({j for r in st.hidden for j in st.part_of(r)}), np.int64)

    def part_tints(self) -> list:
        """The mesh tints this frame: the selected part, over it a cut's two halves."""
        st = self.studio
        tints = []
        if st.selected_joint is not None:
            tints.append((st.part_of(st.selected_joint), display.TINT_SELECTED))
        for root, rgb in zip(st.flash_roots(), display.TINT_HALVES):
            tints.append((st.part_of(root), rgb))
        return [(js, c) for js, c in tints if js]

    def _overlays(self) -> None:
        """What the viewport shows over the render: the selected bone, a drag in progress, the
        stroke being drawn, the count-in, REC."""
        st = self.studio
        dl = imgui.get_background_draw_list()
        vx, vy, vw, vh = self.layout.viewport
        off = np.array([vx, vy])
        ch = st.character
        if ch is not None and self.screen is not None:
            sk = ch.skeleton
            if st.selected_joint in sk.names:
                j = sk.index(st.selected_joint)
                p = int(sk.parent[j])
                if p >= 0:
                    dl.add_line(tuple(self.screen[p] + off), tuple(self.screen[j] + off), col32(255, 150, 40), 5.0)
                dl.add_circle(tuple(self.screen[j] + off), 8.0, col32(255, 150, 40), 0, 2.0)
            for names in ([st.bind_target] if st.bind_target else []):
                idx = [sk.index(n) for n in names if n in sk.names]
                for a, b in zip(idx[:-1], idx[1:]):
                    dl.add_line(tuple(self.screen[a] + off), tuple(self.screen[b] + off), col32(255, 150, 40), 4.0)
            d = self.drag
            if d is not None and d.kind == "part" and d.moved:
                shift = np.array([d.x - d.x0, d.y - d.y0])
                for j in self.part_joints(d.part):
                    p = int(sk.parent[j])
                    if p >= 0 and j != d.part:
                        dl.add_line(tuple(self.screen[p] + off + shift), tuple(self.screen[j] + off + shift),
                                    col32(255, 220, 120), 2.0)
                onto = self.drop_target(d)
                if onto is not None:
                    dl.add_circle(tuple(self.screen[onto] + off), 12.0, col32(120, 255, 120), 0, 3.0)
            elif d is not None and d.kind == "pose" and d.moved:
                p = int(sk.parent[d.joint])
                dl.add_line(tuple(self.screen[p] + off), (d.x + vx, d.y + vy), col32(255, 220, 120), 3.0)
            elif d is not None and d.kind == "stroke" and len(d.points) > 1:
                pts = [(x + vx, y + vy) for x, y in d.points]
                dl.add_polyline(pts, col32(255, 255, 255), 2.0, 0)
        left = st.count_in_left
        font = imgui.get_font()
        if left is not None:
            self.count_in_box = display.draw_count_in(imgui.get_foreground_draw_list(), (vx, vy, vw, vh),
                                                      f"{int(np.ceil(left))}", COUNT_IN, COUNT_IN_EDGE)
        if st.session.recording:
            dl.add_circle_filled((vx + 20, vy + 20), 9.0, col32(230, 40, 40))
            dl.add_text(font, 20.0, (vx + 34, vy + 9), col32(255, 90, 90), "REC")
        if st.dwell_on and st.dwell_progress > 0:
            dl.add_circle((vx + vw - 30, vy + 30), 16.0, col32(90, 90, 90), 0, 4.0)
            a0 = -np.pi / 2
            a1 = a0 + 2 * np.pi * st.dwell_progress
            arc = [(vx + vw - 30 + 16 * np.cos(a), vy + 30 + 16 * np.sin(a)) for a in np.linspace(a0, a1, 24)]
            dl.add_polyline(arc, col32(40, 230, 255), 4.0, 0)

    # ------------------------------------------------------------------ status file, closing
    def status(self) -> dict:
        return window_status(self)

    def write_status(self) -> None:
        try:
            write_json(self.status_path, self.status(), indent=None)
        except OSError as e:
            self.studio.message, self.studio.message_ok = f"status file: {e}", False

    def bench_report(self) -> dict:
        return bench_report(self)

    def close(self) -> None:
        if self.status_path:
            self.write_status()
        if self.bench_out:
            write_json(self.bench_out, self.bench_report())
        self.studio.finish()
        try:
            self.impl.shutdown()
            imgui.destroy_context()
        except Exception:  # the context may already be gone with the window
            pass
        if self.camera is not None:
            self.camera.source.close()
        self.renderer.close()
