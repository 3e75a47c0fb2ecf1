"""What the mouse and the keys do in the studio: the viewport's clicks and drags for each tool,
orbit / pan / zoom, and every key of :data:`app.studio.keys.KEYS`.

:class:`Interaction` is mixed into the window: it reads ``self.studio`` (the Studio),
``self.screen`` / ``self.visible`` (the character's joints in render pixels, this frame) and
``self.layout`` (where the viewport is), and turns each gesture into Studio actions, which are
session commands. Coordinates here are viewport pixels, x right, y down.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from animesh.app.studio.view import (
    chain_through,
    drag_rotation,
    pick_bone,
    pick_joint,
    shape_root,
    unproject_to_plane,
)

CLICK_PX = 4.0        # a press that moves less than this is a click
SETTLE_SECONDS = 0.4  # the camera is at rest this long after the last wheel step or SpaceMouse push
STEP_SECONDS = 0.1    # , and . move the playhead this much; Shift+arrows shift a take this much


@dataclass
class Drag:
    """A gesture in the viewport from press to release."""

    kind: str                 # orbit, pan, part, pose, stroke, click
    button: int
    x0: float
    y0: float
    x: float
    y: float
    joint: int | None = None  # the bone (end joint) or joint pressed
    at: float = 0.5
    part: int | None = None   # the shape root a part drag moves
    points: list = field(default_factory=list)

    @property
    def moved(self) -> bool:
        return abs(self.x - self.x0) + abs(self.y - self.y0) >= CLICK_PX


class Interaction:
    """Mouse and keys (mixed into the studio window)."""

    drag: Drag | None = None
    _settle_at: float | None = None

    # ---- mouse in the viewport -------------------------------------------------------
    def to_viewport(self, x: float, y_up: float) -> tuple[float, float, bool]:
        """Window event coordinates (pyglet: y up) → viewport pixels (y down), and inside?"""
        vx, vy, vw, vh = self.layout.viewport
        px, py = x - vx, (self.window_size[1] - y_up) - vy
        return px, py, 0 <= px < vw and 0 <= py < vh

    def viewport_press(self, x: float, y: float, button: int, mods: int) -> None:
        from pyglet.window import key, mouse

        st = self.studio
        alt, shift = bool(mods & key.MOD_ALT), bool(mods & key.MOD_SHIFT)
        if button == mouse.MIDDLE or (button == mouse.RIGHT and shift):
            self.drag = Drag("pan", button, x, y, x, y)
            return
        if button == mouse.RIGHT or (button == mouse.LEFT and alt):
            self.drag = Drag("orbit", button, x, y, x, y)
            return
        if button != mouse.LEFT or st.character is None or self.screen is None:
            return
        par = st.character.skeleton.parent
        hit = pick_bone(self.screen, self.visible, par, x, y)
        joint, at = hit if hit is not None else (pick_joint(self.screen, self.visible, x, y), 0.5)
        tool = st.tool
        if tool == "sketch":
            self.drag = Drag("stroke", button, x, y, x, y, points=[(x, y)])
        elif tool == "pose" and hit is not None:
            self.drag = Drag("pose", button, x, y, x, y, joint=joint)
        elif tool == "select" and joint is not None:
            st.selected_joint = st.character.skeleton.names[joint]
            self.drag = Drag("part", button, x, y, x, y, joint=joint, part=shape_root(par, joint))
        else:
            self.drag = Drag("click", button, x, y, x, y, joint=joint if hit is not None else None, at=at)

    def viewport_motion(self, x: float, y: float, dx: float, dy_down: float) -> None:
        d = self.drag
        if d is None:
            return
        d.x, d.y = x, y
        if d.kind == "orbit":
            self.studio.view.orbit(dx, dy_down)
        elif d.kind == "pan":
            self.studio.view.pan(dx, dy_down, int(self.layout.viewport[3]))
        elif d.kind == "stroke":
            lx, ly = d.points[-1]
            if abs(x - lx) + abs(y - ly) >= 3.0:
                d.points.append((x, y))

    def viewport_release(self, x: float, y: float) -> None:
        d, self.drag = self.drag, None
        if d is None:
            return
        d.x, d.y = x, y
        st = self.studio
        if d.kind in ("orbit", "pan"):
            if d.moved:
                st.view_changed()
            return
        ch = st.character
        if ch is None:
            return
        names = ch.skeleton.names
        if d.kind == "part":
            if d.moved:
                self._drop_part(d)
            return
        if d.kind == "pose":
            if d.moved:
                p = int(ch.skeleton.parent[d.joint])
                turn = drag_rotation(self.screen[p], self.screen[d.joint], (x, y), st.view.direction)
                st.pose_bone(names[d.joint], turn)
            return
        if d.kind == "stroke":
            self._finish_stroke(d)
            return
        if d.moved or d.joint is None:
            return
        bone = names[d.joint]
        if st.tool == "cut":
            st.cut(bone, d.at)
        elif st.tool == "insert":
            st.insert_node(bone, d.at)
        elif st.tool == "bind":
            st.pick_bind_target([names[j] for j in chain_through(ch.skeleton.parent, d.joint)])
        elif st.tool == "paste":
            if st.selected_take is None:
                st.message, st.message_ok = "paste: select a take in the timeline first", False
            else:
                st.paste_take(st.selected_take, [names[j] for j in chain_through(ch.skeleton.parent, d.joint)])
        else:
            st.selected_joint = bone

    def part_joints(self, root: int) -> np.ndarray:
        return np.asarray(self.studio.character.skeleton.subtree(root), np.int64)

    def drop_target(self, d: Drag) -> int | None:
        """The joint of another shape under the dragged part's root, or None."""
        inside = set(self.part_joints(d.part).tolist())
        others = [j for j in range(len(self.screen)) if j not in inside]
        return pick_joint(self.screen, self.visible, d.x, d.y, radius=16, among=others) if others else None

    def _drop_part(self, d: Drag) -> None:
        st = self.studio
        names = st.character.skeleton.names
        onto = self.drop_target(d)
        if onto is not None:
            st.merge(names[d.part], names[onto])
            return
        if st.character.skeleton.parent[d.part] >= 0:
            return  # only a whole shape moves freely; a connected part is merged or left
        jp = st.joint_positions()
        depth = float((jp[d.part] - (st.view.target + st.view.offset)) @ st.view.direction)
        s = st.view.world_per_pixel(int(self.layout.viewport[3]), max(depth, 1e-3))
        right = np.cross(st.view.direction, st.view.up)
        st.move_part(names[d.part], right * (d.x - d.x0) * s - st.view.up * (d.y - d.y0) * s)

    def _finish_stroke(self, d: Drag) -> None:
        st = self.studio
        vw, vh = int(self.layout.viewport[2]), int(self.layout.viewport[3])
        cam = st.view.camera(vw / vh)
        pts = unproject_to_plane(cam, np.asarray(d.points), vw, vh, st.view.target, st.view.direction)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        self.sketch_count = getattr(self, "sketch_count", 0) + 1
        st.sketch(pts, name=f"sketch{self.sketch_count}")

    def viewport_scroll(self, steps: float, now: float) -> None:
        self.studio.view.zoom(steps)
        self._settle_at = now

    def settle(self, now: float) -> None:
        """Tell matching about a camera that a wheel or a SpaceMouse moved, once it rests."""
        if self._settle_at is not None and now - self._settle_at >= SETTLE_SECONDS:
            self._settle_at = None
            self.studio.view_changed()

    # ---- keys --------------------------------------------------------------------------
    def shortcut(self, symbol: int, mods: int, now: float) -> bool:
        """Run the action of a key; True when the key was one."""
        from pyglet.window import key as K

        st = self.studio
        ctrl, shift = bool(mods & K.MOD_CTRL), bool(mods & K.MOD_SHIFT)
        if ctrl:
            table = {K.Z: st.redo if shift else st.undo, K.Y: st.redo, K.O: lambda: self.open_dialog("open"),
                     K.A: lambda: self.open_dialog("add"),
                     K.S: (lambda: self.open_dialog("save")) if shift else self.save,
                     K.E: lambda: self.open_dialog("export"), K.Q: self.request_close, K.B: st.bind_now,
                     K.C: lambda: st.selected_joint and st.copy_part(st.selected_joint),
                     K.HOME: lambda: st.set_loop(start=st.playhead), K.END: lambda: st.set_loop(end=st.playhead)}
        elif shift:
            table = {K.DELETE: lambda: st.selected_take and st.delete_take(st.selected_take),
                     K.LEFT: lambda: st.selected_take and st.shift_take(st.selected_take, -STEP_SECONDS),
                     K.RIGHT: lambda: st.selected_take and st.shift_take(st.selected_take, STEP_SECONDS),
                     K.HOME: lambda: st.trim_take(start=st.playhead), K.END: lambda: st.trim_take(end=st.playhead)}
        else:
            table = {K.M: st.match, K.N: lambda: st.cycle(1), K.RIGHT: lambda: st.cycle(1), K.P: lambda: st.cycle(-1),
                     K.LEFT: lambda: st.cycle(-1), K.RETURN: st.select, K.ENTER: st.select, K.X: st.release,
                     K.E: lambda: setattr(st, "extend", not st.extend), K.Y: lambda: st.set_flip_y(not st.flip_y),
                     K.V: st.suggested_view, K.R: st.record, K.SPACE: st.play_toggle, K.L: st.loop_toggle,
                     K.HOME: lambda: st.seek(0.0), K.COMMA: lambda: st.seek(st.playhead - STEP_SECONDS),
                     K.PERIOD: lambda: st.seek(st.playhead + STEP_SECONDS),
                     K.BRACKETLEFT: lambda: self.pick_take(-1), K.BRACKETRIGHT: lambda: self.pick_take(1),
                     K.U: lambda: st.selected_take and st.mute(st.selected_take),
                     K.O: lambda: st.selected_take and st.solo(st.selected_take),
                     K.Q: lambda: self.set_tool("select"), K.C: lambda: self.set_tool("cut"),
                     K.I: lambda: self.set_tool("insert"), K.G: lambda: self.set_tool("pose"),
                     K.B: lambda: self.set_tool("bind"), K.T: lambda: self.set_tool("paste"),
                     K.D: lambda: self.set_tool("sketch"), K.S: st.split_take,
                     K.DELETE: lambda: st.selected_joint and st.delete_part(st.selected_joint),
                     K.BACKSPACE: lambda: st.selected_joint and st.remove_node(st.selected_joint),
                     K.K: self.toggle_skeleton, K.F: st.frame_all, K.TAB: self.toggle_panels,
                     K.F1: lambda: setattr(self, "show_help", not self.show_help)}
        action = table.get(symbol)
        if action is None:
            return False
        action()
        return True

    def pick_take(self, step: int) -> None:
        lanes = self.studio.lanes()
        if not lanes:
            return
        names = [ln.name for ln in lanes]
        cur = names.index(self.studio.selected_take) if self.studio.selected_take in names else (-1 if step > 0 else 0)
        self.studio.selected_take = names[(cur + step) % len(names)]

    def set_tool(self, name: str) -> None:
        self.studio.tool = name
        self.drag = None
        if name == "bind":
            self.studio.message, self.studio.message_ok = (
                "bind by hand: click a chain of the performer (inset), then a chain of the character; "
                "Ctrl+B binds", True)
