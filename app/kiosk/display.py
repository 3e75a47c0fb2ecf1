"""What the kiosk shows: the creatures side by side (systems.render's Renderer), each part a
child drives or is about to choose tinted in their colour, the dwell ring, each child's mirror
figure, and the pictures of app.kiosk.pictures — composed into one frame (numpy, (H, W, 3)
uint8) and, with a display, shown full screen without a cursor; the only way out is the
configured key chord (Escape and closing the window do nothing).

The frame is composed the same way headless (EGL or the software rasterizer), so tests and
the README pictures see exactly what the screen shows.
"""
from __future__ import annotations

import ctypes
import math
import time

import numpy as np
from PIL import Image, ImageDraw

from animesh.app.kiosk import pictures as pics
from animesh.app.kiosk.bodies import metres
from animesh.app.kiosk.colours import CHOOSING_TINT, CHOSEN_TINT
from animesh.app.kiosk.config import parse_chord
from animesh.engine.errors import UserError
from animesh.systems.capture import capture_of
from animesh.systems.layout import display_joints, skinned_mesh
from animesh.systems.render.renderer import Camera, Renderer

SLOT = 1.45          # world units between creatures
CREATURE_SIZE = 1.0  # each creature is scaled to this height (or 1.25 wide)
DEFAULT_COLOUR = (0.78, 0.74, 0.70)
FULL_SCREEN = {"nap", "come_closer"}
NAP_TEXT, CLOSER_TEXT = "Taking a nap... back soon!", "Come closer!"
VIEW_HALF = 0.55      # tan of half a body camera's horizontal view (Kinect v1 57 deg; v2's 70 deg sees a little more)
FIGURE_SPREAD = 0.44  # a child at the edge of the view is drawn this share of the width off centre


def _placement(character) -> tuple[float, np.ndarray]:
    """(scale, offset) that stand a creature's rest mesh CREATURE_SIZE tall, centred on x = 0,
    its middle at y = 0.5."""
    v = character.skin.rest_vertices if character.skin is not None and character.skin.vertex_count else None
    if v is None:
        return 1.0, np.zeros(3)
    lo, hi = v.min(0), v.max(0)
    size = hi - lo
    s = CREATURE_SIZE / max(size[1], size[0] / 1.25, 1e-6)
    centre = 0.5 * (lo + hi)
    return float(s), np.array([-centre[0] * s, 0.5 - centre[1] * s, -centre[2] * s])


def part_weight(skin, joints: set[int]) -> np.ndarray:
    """(V,) float32: how much of each vertex the joints move (the sum of their skin weights)."""
    inset = np.zeros(int(skin.joints.max()) + 1 if skin.vertex_count else 1, np.float32)
    idx = [j for j in joints if j < len(inset)]
    inset[idx] = 1.0
    return (skin.weights * inset[skin.joints]).sum(axis=1)


POINTER_IDLE = 3.0  # seconds a moved mouse pointer stays shown (a kiosk that takes pointer input)


class Window:
    """The renderer's window made a kiosk: full screen, no cursor, events swallowed but the exit
    chord. Frames go up as a texture blitted to the screen (letterboxed, bars in ``bar``).
    ``pointer``: the kiosk takes pointer input (the drawing station): a mouse that moves shows
    its pointer, for POINTER_IDLE seconds after it last moved (a touch screen shows it where the
    finger last was, as briefly), so a person with a real mouse does not tap blind."""

    def __init__(self, renderer: Renderer, fullscreen: bool, exit_keys: str, pointer: bool = False) -> None:
        from pyglet import gl
        from pyglet.window import key
        self.gl = gl
        self.renderer = renderer
        self.win = renderer.window
        renderer.open_window("animesh kiosk")
        if fullscreen:
            self.win.set_fullscreen(True)
        self.win.set_mouse_visible(False)
        self.takes_pointer = bool(pointer)
        self.pointer_visible = False
        self._moved_at = -np.inf
        mods, name = parse_chord(exit_keys)
        names = {"escape": "ESCAPE", "end": "END", "home": "HOME", "delete": "DELETE", "backspace": "BACKSPACE",
                 "space": "SPACE", "tab": "TAB", "return": "RETURN", "insert": "INSERT", "pause": "PAUSE",
                 "pageup": "PAGEUP", "pagedown": "PAGEDOWN"}
        sym = names.get(name) or (f"_{name}" if name.isdigit() else name.upper())
        self.symbol = getattr(key, sym)
        bits = {"ctrl": key.MOD_CTRL, "shift": key.MOD_SHIFT, "alt": key.MOD_ALT, "super": key.MOD_WINDOWS}
        self.mask = 0
        for m in mods:
            self.mask |= bits[m]
        self.exit_requested = False
        self.keys_ignored = 0
        self.win.push_handlers(on_key_press=self._key, on_key_release=lambda *a: True, on_close=lambda: True,
                               on_text=lambda *a: True)
        self._tex = self._fbo = None
        self.size = (renderer.width, renderer.height)
        self.pointer: list[tuple[str, float, float]] = []  # (press|drag|release, x, y) in frame pixels
        self._box = (0, 0, 1.0, renderer.width, renderer.height)  # where the frame went: x0, y0, scale, w, h
        self.win.push_handlers(
            on_mouse_motion=lambda x, y, *a: self._mouse("move", x, y),
            on_mouse_press=lambda x, y, *a: self._mouse("press", x, y),
            on_mouse_drag=lambda x, y, *a: self._mouse("drag", x, y),
            on_mouse_release=lambda x, y, *a: self._mouse("release", x, y))

    def _mouse(self, kind: str, x: float, y: float) -> bool:
        """A mouse (or touch screen) event, from window points to frame pixels (y down); a move
        only shows the pointer."""
        if self.takes_pointer:
            self._moved_at = time.monotonic()
            if not self.pointer_visible:
                self.win.set_mouse_visible(True)
                self.pointer_visible = True
        if kind == "move":
            return True
        x0, y0, scale, w, h = self._box
        ww, wh = self.win.get_size()
        fw, fh = self.size
        fx, fy = x * fw / max(ww, 1), y * fh / max(wh, 1)
        if len(self.pointer) < 4096:
            self.pointer.append((kind, (fx - x0) / scale, h - (fy - y0) / scale))
        return True

    def _key(self, symbol, modifiers):
        if symbol == self.symbol and (modifiers & self.mask) == self.mask:
            self.exit_requested = True
        else:
            self.keys_ignored += 1
        return True  # nothing else reaches pyglet's handlers (Escape would close the window)

    def _gen(self, fn) -> int:
        h = ctypes.c_uint(0)
        fn(1, ctypes.byref(h))
        return h.value

    def show(self, frame: np.ndarray) -> None:
        """Put the frame on the screen and handle the window's events."""
        gl = self.gl
        h, w = frame.shape[:2]
        self.win.switch_to()
        if self._tex is None:
            self._tex = self._gen(gl.glGenTextures)
            gl.glBindTexture(gl.GL_TEXTURE_2D, self._tex)
            gl.glTexImage2D(gl.GL_TEXTURE_2D, 0, gl.GL_RGB8, w, h, 0, gl.GL_RGB, gl.GL_UNSIGNED_BYTE, None)
            for k in (gl.GL_TEXTURE_MIN_FILTER, gl.GL_TEXTURE_MAG_FILTER):
                gl.glTexParameteri(gl.GL_TEXTURE_2D, k, gl.GL_LINEAR)
            self._fbo = self._gen(gl.glGenFramebuffers)
            gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self._fbo)
            gl.glFramebufferTexture2D(gl.GL_FRAMEBUFFER, gl.GL_COLOR_ATTACHMENT0, gl.GL_TEXTURE_2D, self._tex, 0)
        up = np.ascontiguousarray(frame[::-1])
        gl.glBindTexture(gl.GL_TEXTURE_2D, self._tex)
        gl.glPixelStorei(gl.GL_UNPACK_ALIGNMENT, 1)
        gl.glTexSubImage2D(gl.GL_TEXTURE_2D, 0, 0, 0, w, h, gl.GL_RGB, gl.GL_UNSIGNED_BYTE, up.ctypes.data)
        gl.glBindTexture(gl.GL_TEXTURE_2D, 0)
        fw, fh = self.win.get_framebuffer_size()
        gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, self._fbo)
        gl.glBindFramebuffer(gl.GL_DRAW_FRAMEBUFFER, 0)
        gl.glViewport(0, 0, fw, fh)
        bar = frame[-1, 0] / 255.0
        gl.glClearColor(float(bar[0]), float(bar[1]), float(bar[2]), 1.0)
        gl.glClear(gl.GL_COLOR_BUFFER_BIT)
        scale = min(fw / w, fh / h)
        dw, dh = int(w * scale), int(h * scale)
        x0, y0 = (fw - dw) // 2, (fh - dh) // 2
        gl.glBlitFramebuffer(0, 0, w, h, x0, y0, x0 + dw, y0 + dh, gl.GL_COLOR_BUFFER_BIT, gl.GL_LINEAR)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)
        self.win.flip()
        self.size = (fw, fh)
        self._box = (x0, y0, scale, w, h)
        self.events()

    def events(self) -> None:
        """Handle the window's events; hide a pointer that has been still for POINTER_IDLE."""
        self.win.dispatch_events()
        if self.pointer_visible and time.monotonic() - self._moved_at > POINTER_IDLE:
            self.win.set_mouse_visible(False)
            self.pointer_visible = False


class Display:
    """Composes the kiosk's frames (see the module docstring). ``window``: show them (a display
    must exist; else frames are only composed). ``invitation``: the attract line."""

    def __init__(self, width: int, height: int, window: bool, fullscreen: bool = True,
                 exit_keys: str = "ctrl+shift+q", invitation: str = "Come and play!", pointer: bool = False) -> None:
        self.w, self.h = int(width), int(height)
        self.renderer = Renderer(self.w, self.h, headless=None if window else True)
        self.window = None
        if window:
            if self.renderer.backend != "window":
                why = self.renderer.why_not or f"the renderer has no window ({self.renderer.backend})"
                self.renderer.close()
                raise UserError(f"no window: {why}")
            self.window = Window(self.renderer, fullscreen, exit_keys, pointer)
        self.invitation_text = invitation
        self.pictures = pics.Pictures(self.w, self.h)
        self.frame: np.ndarray | None = None
        self._placements: dict = {}
        self._tris: tuple | None = None
        self.camera: Camera | None = None
        self.drawing = None  # the drawing station (app.kiosk.drawing), with [draw] enabled

    def pointer_events(self) -> list[tuple[str, float, float]]:
        """The mouse (touch) events since the last call: (press, drag or release, x, y) in frame pixels."""
        if self.window is None:
            return []
        out, self.window.pointer = self.window.pointer, []
        return out

    @property
    def exit_requested(self) -> bool:
        return self.window is not None and self.window.exit_requested

    def _scene_camera(self, n: int) -> Camera:
        width = max(n, 1) * SLOT
        aspect = self.w / self.h
        tan = math.tan(math.radians(35.0) / 2)
        # The creatures' row fills the upper part; the figures get the bottom fifth.
        d = max(0.5 * width * 1.02 / (tan * aspect), 0.5 * CREATURE_SIZE * 1.22 / tan)
        return Camera(eye=(0.0, 0.4, d), target=(0.0, 0.4, 0.0), up=(0, 1, 0), aspect=aspect)

    def _placement(self, stage_index: int, character) -> tuple[float, np.ndarray]:
        # Held with the skin it was made for, so an edit (a new skin) is noticed by identity.
        hit = self._placements.get(stage_index)
        if hit is None or hit[0] is not character.skin:
            hit = self._placements[stage_index] = (character.skin, _placement(character))
        return hit[1]

    def draw(self, director, now: float) -> np.ndarray:
        """The frame for the director's screen at kiosk time ``now``."""
        screen = director.screen
        if screen == "drawing" and self.drawing is not None:
            img = self.drawing.picture(now)
        elif screen in FULL_SCREEN:
            img = self.pictures.get(screen, now, NAP_TEXT if screen == "nap" else CLOSER_TEXT).copy()
        else:
            img = self._creatures(director, now)
        self.frame = np.asarray(img, np.uint8)
        if self.window is not None:
            self.window.show(self.frame)
        return self.frame

    def _creatures(self, director, now: float) -> Image.Image:
        stages = director.stages
        n = len(stages)
        cam = self.camera = self._scene_camera(n)
        verts, norms, tris, cols = [], [], [], []
        tints: dict[int, list] = {i: [] for i in range(n)}
        pulse = 0.5 + 0.5 * math.sin(2 * math.pi * now / 1.2)
        for perf in director.performers.values():
            i = stages.index(perf.stage)
            opt = perf.option or (perf.chooser.current if perf.chooser is not None else None)
            if opt is not None:
                lo, hi = CHOOSING_TINT  # strong enough that the blend reads as their colour
                strength = CHOSEN_TINT if perf.option is not None else lo + (hi - lo) * pulse
                tints[i].append((opt.joints, np.asarray(perf.colour, np.float32) / 255.0, strength))
        base = 0
        centres = {}
        for i, st in enumerate(stages):
            s = st.session
            ch = s.character
            if ch is None or ch.skin is None or not ch.skin.vertex_count:
                continue
            scale, off = self._placement(i, ch)
            off = off + np.array([(i - (n - 1) / 2) * SLOT, 0.0, 0.0])
            v, nn = skinned_mesh(s.world, s.ce)
            verts.append(v * scale + off)
            norms.append(nn)
            tris.append(ch.skin.triangles + base)
            base += len(v)
            c = (np.broadcast_to(np.asarray(ch.skin.colors, np.float32), v.shape) if ch.skin.colors is not None
                 else np.broadcast_to(np.asarray(DEFAULT_COLOUR, np.float32), v.shape)).copy()
            for joints, colour, strength in tints[i]:
                w = (part_weight(ch.skin, joints) * strength)[:, None]
                c = c * (1 - w) + colour[None] * w
            cols.append(c)
            jp = display_joints(s.world, s.ce)
            centres[i] = (jp, scale, off)
        if verts:
            v = np.concatenate(verts).astype(np.float32)
            frame = self.renderer.render(v, np.concatenate(norms), np.concatenate(tris), camera=cam,
                                         colors=np.concatenate(cols))
        else:
            frame = self.renderer.render(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32),
                                         np.zeros((0, 3), np.int32), camera=cam)
        img = Image.fromarray(frame)
        d = ImageDraw.Draw(img)
        self._overlays(img, d, director, now, centres, n)
        if director.screen in ("attract", "waiting"):
            inv = self.pictures.get("invitation", now, self.invitation_text)
            img.paste(inv, ((self.w - inv.width) // 2, self.h - inv.height - int(0.03 * self.h)), inv)
            if self.drawing is not None:
                self.drawing.invite(img, now)
        return img

    def _overlays(self, img, d, director, now: float, centres: dict, n: int) -> None:
        stages = director.stages
        cam = self.camera
        phase = (now / 2.0) % 1.0
        cues = 0
        for perf in director.performers.values():
            i = stages.index(perf.stage)
            if perf.chooser is not None and perf.chooser.current is not None and i in centres:
                jp, scale, off = centres[i]
                joints = sorted(perf.chooser.current.joints)
                p = cam.project(jp[joints].mean(axis=0)[None] * scale + off, self.w, self.h)[0]
                if np.all(np.isfinite(p)):
                    pics.ring(d, p, 0.075 * self.h, perf.chooser.progress, perf.colour)
            if perf.chooser is not None:
                # What to do, for a child who cannot read: the drawn child freezes, the ring fills.
                cue = pics.freeze_cue(self.h, phase, perf.chooser.progress, perf.colour)
                # In the top corner of the creature's slot, clear of the creature itself.
                x = int(min(self.w * i / max(n, 1) + 0.02 * self.w, self.w - cue.width))
                img.paste(cue, (x, int(0.02 * self.h) + cues * (cue.height + int(0.01 * self.h))), cue)
                cues += 1
            on_stage = list(perf.stage.session.performers)
            k = on_stage.index(perf.id) if perf.id in on_stage else 0
            x = self._figure(d, perf, i, n, k, len(on_stage))
            if perf.hint and x is not None:
                pics.edge_hint(d, x, self.h, 0.09 * self.h, perf.hint, phase)

    def figure_x(self, bmap, pos: np.ndarray, conf: np.ndarray) -> float | None:
        """Where across the frame (pixels) a body stands, as in a mirror: its root's bearing
        from the sensor (x / z; a Kinect's +x is the child's own right, so no flip) spread over
        the frame's width. None when the root is not seen (or the device is no body camera)."""
        r = bmap.root
        if bmap.leap or r is None or conf[r] < 0.3 or not np.all(np.isfinite(pos[r])) or pos[r, 2] <= 0.1:
            return None
        bearing = float(np.clip(pos[r, 0] / (pos[r, 2] * VIEW_HALF), -1.0, 1.0))
        return self.w * (0.5 + FIGURE_SPREAD * bearing)

    def _figure(self, d, perf, i: int, n: int, k: int, of: int) -> float | None:
        """The child's mirror figure at the bottom of the frame, where the child stands (see
        :meth:`figure_x`; a device that cannot tell: under their creature, ``i`` of ``n``, the
        ``k``-th of ``of`` children on it that far from its middle). Returns its x (pixels)."""
        session = perf.stage.session
        slot = session.performers.get(perf.id)
        cap = capture_of(session.world, slot.se) if slot is not None else None
        frame = cap.latest if cap is not None else None  # smoothed, dropouts held
        if frame is None or frame.positions is None:
            frame = perf.person.raw
        if frame is None or frame.positions is None:
            return None
        bmap = perf.person.bmap
        pos, conf = metres(bmap, frame)
        ok = (conf >= 0.3) & np.all(np.isfinite(pos), axis=1)
        if not ok.any():
            return None
        pts = pos[:, :2].astype(np.float64)
        pts[~ok] = np.nan
        lo, hi = np.nanmin(pts, axis=0), np.nanmax(pts, axis=0)
        s = 0.2 * self.h / (0.5 if bmap.leap else 1.8)  # a child's height fills a fifth of the frame
        mid_x = self.figure_x(bmap, pos, conf)
        if mid_x is None:
            slot_x = self.w * (0.5 + (i - (n - 1) / 2) / max(n, 1))
            mid_x = slot_x + (k - (of - 1) / 2) * 0.16 * self.w / max(n, 1)
        px = mid_x + (pts[:, 0] - 0.5 * (lo[0] + hi[0])) * s
        py = self.h * 0.97 - (pts[:, 1] - lo[1]) * s
        parents = perf.person.topology.skeleton.parent
        pics.figure(d, np.stack([px, py], axis=1), parents, perf.colour, bmap.head, max(0.008 * self.h, 2))
        return float(mid_x)

    def screenshot(self) -> np.ndarray | None:
        return None if self.frame is None else self.frame.copy()

    def close(self) -> None:
        self.renderer.close()
