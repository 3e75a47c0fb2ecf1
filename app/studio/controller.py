"""The studio without its window: one Session and every action a person can take, each sent as
session commands (``Session.execute``), so what the studio did is its session log.

:class:`Studio` also keeps what is only the studio's: the viewport camera (an OrbitView), the
selected joint and take, the tool, the count-in before a take, the dwell that selects a held
pose, the foot-pedal key, the undo groups (one click that sends several edits — solo, a take
shifted on two arms — is one Ctrl+Z), the project path and whether it has unsaved changes. It
ticks the session at its fixed rate from the wall clock (:meth:`Studio.advance`), whatever the
frame rate, and writes ``session-log.json`` after every command, and autosaves.
"""
from __future__ import annotations

import os
import traceback

import numpy as np

from animesh.app.session.core import Session, pose_rows
from animesh.app.session.runner import Autosave
from animesh.app.studio.candidates import ShownCandidates
from animesh.app.studio.history import history, op_label, plural
from animesh.app.studio.match_actions import MatchActions
from animesh.app.studio.take_actions import TakeActions
from animesh.app.studio.view import OrbitView, shape_root
from animesh.components import quat
from animesh.engine.clock import DEFAULT_DT
from animesh.engine.fileio import write_json
from animesh.systems.layout import display_joints
from animesh.systems.matching.ranking import character_positions, suggest_view
from animesh.systems.matching.views import as_view

LOG_NAME = "session-log.json"
SCRIPT_NAME = "session-script.json"  # the same commands as a script: animesh session --script replays it
ERRORS_NAME = "studio-errors.log"
CUT_FLASH_SECONDS = 1.5       # how long a cut shows its two halves in two tints

def script_of(entries: list[dict]) -> list[dict]:
    """Session log entries as a session script: ``{"t", "do", ...arguments}`` each."""
    logged = ("tick", "t", "do", "ok", "result", "error")
    return [{"t": e["t"], "do": e["do"], **{k: v for k, v in e.items() if k not in logged}}
            for e in entries if "t" in e]




class Studio(MatchActions, TakeActions):
    """The session and its actions (source and matching: app.studio.match_actions; takes and
    the timeline: app.studio.take_actions). ``out`` is the folder of the session log, the
    autosave and the error log. Every public action returns the log entry of its (last)
    command, or None when it sent none (``message`` says why)."""

    def __init__(self, out: str, dt: float = DEFAULT_DT, autosave: bool = True) -> None:
        os.makedirs(out, exist_ok=True)
        self.session = Session(dt)
        self.out = out
        self.log_path = os.path.join(out, LOG_NAME)
        self.autosave = Autosave(out if autosave else None)
        self.message = "open a character (Ctrl+O) or connect a source"
        self.message_ok = True
        self.project_path: str | None = None
        self._saved_marker = self._marker()
        self.view = OrbitView(np.zeros(3))
        self.aspect = 16.0 / 9.0
        self.tool = "select"
        self.selected_joint: str | None = None
        self.selected_take: str | None = None
        self.hidden: set[str] = set()      # parts (their root joints) the viewport does not draw
        self.flash: tuple[list[str], float] | None = None  # the halves of a cut (roots), shown until a time
        self.show_skeleton = True
        self.count_in_seconds = 3.0
        self.count_in_end: float | None = None
        self.dwell_on = False
        self.dwell_seconds = 2.0
        self._dwell_key = None
        self._dwell_pose: np.ndarray | None = None
        self._dwell_since = 0.0
        self._pedal_down: float | None = None
        self._pedal_fired = False
        self.source_args: dict | None = None
        self.source_joints: list[str] | None = None
        self.extend = False
        self.flip_y = False
        self.root_motion = "scale"   # the performer's travel moves the character (off, scale, copy)
        self.symmetry_phase = 0.0    # seconds each symmetric copy follows behind the one before
        self.top = 8
        self.shown = ShownCandidates()
        self.bind_source: list[str] | None = None
        self.bind_target: list[str] | None = None
        self.bind_pairs: list[str] = []
        self._groups: list[int] = []
        self._redo_groups: list[int] = []
        self._last_now: float | None = None  # the wall time of the last advance
        self._drawn_changes = -1
        self.internal_errors = 0

    # ------------------------------------------------------------------ state
    @property
    def character(self):
        return self.session.character

    @property
    def timeline(self):
        return self.session.timeline

    def _marker(self):
        log = self.session.log
        if log is None:
            return None
        # The objects themselves (held by the marker, so compared by identity safely).
        return (log, log.cursor, log.ops[log.cursor - 1] if log.cursor else None)

    @property
    def dirty(self) -> bool:
        """Something changed since the project was opened or saved."""
        if self.character is None:
            return False
        now, saved = self._marker(), self._saved_marker
        if now is None or saved is None:
            return now is not saved
        return not (now[0] is saved[0] and now[1] == saved[1] and now[2] is saved[2])

    @property
    def title(self) -> str:
        if self.project_path:
            name = os.path.basename(self.project_path)
        elif self.character is not None:
            name = f"{self.character.name} (unsaved project)"
        else:
            name = "no character"
        return f"animesh studio - {name}{' *' if self.dirty else ''}"

    # ------------------------------------------------------------------ commands
    def command(self, do: str, args: dict | None = None) -> dict:
        """Send one session command now (between ticks); shows its result or one-line error in
        ``message``; writes the session log."""
        try:
            entry = self.session.execute(do, args or {})
        except Exception as e:  # a bug must not take the studio down: one line, details in a file
            self.internal_errors += 1
            with open(os.path.join(self.out, ERRORS_NAME), "a") as f:
                f.write(f"--- {do} {args!r}\n{traceback.format_exc()}\n")
            entry = {"do": do, "ok": False, "error": f"{do}: internal error: {type(e).__name__}: "
                     f"{str(e).splitlines()[0] if str(e) else ''} (details in {ERRORS_NAME})"}
        if entry["ok"]:
            self.message, self.message_ok = self._summary(entry), True
            self._forget_gone()
        else:
            err = entry["error"]
            self.message, self.message_ok = (err if err.startswith(do) else f"{do}: {err}"), False
        self.write_log()
        return entry

    def _forget_gone(self) -> None:
        """An edit (or its undo) removed joints or takes: the selection and the hidden parts
        no longer name them."""
        ch = self.character
        names = set(ch.skeleton.names) if ch is not None else set()
        if self.selected_joint is not None and self.selected_joint not in names:
            self.selected_joint = None
        if self.selected_take is not None and ch is not None and self.selected_take not in {t.name for t in ch.takes}:
            self.selected_take = None
        self.hidden &= names

    def _summary(self, entry: dict) -> str:
        do, r = entry["do"], entry.get("result", {})
        if do == "edit":
            op = {k: v for k, v in entry.items() if k not in ("tick", "t", "do", "ok", "result", "error")}
            return (f"{op_label(op)}: done ({plural(r.get('joints', 0), 'joint')}, "
                    f"{plural(r.get('takes', 0), 'take')})")
        if do == "record_stop":
            return f"recorded {r.get('take')} on {r.get('part')} ({r.get('duration', 0):.2f} s)"
        if do == "match":
            return f"matching: {r.get('candidates', 0)} candidates"
        if do in ("save", "export"):
            return f"{do}: wrote {r.get('path')}"
        if do == "load":
            return (f"opened {r.get('character')} ({plural(r.get('joints', 0), 'joint')}, "
                    f"{plural(r.get('takes', 0), 'take')})")
        return f"{do}: ok"

    def group(self, commands: list[tuple[str, dict]]) -> dict | None:
        """Send several commands as one action: the edits they make undo as one."""
        log = self.session.log
        before = log.cursor if log is not None else 0
        last = None
        for do, args in commands:
            last = self.command(do, args)
            if not last["ok"]:
                break
        log2 = self.session.log
        if log2 is log and log is not None and log.cursor > before:
            self._groups.append(log.cursor - before)
            self._redo_groups.clear()
        return last

    def edit(self, op: str, **fields) -> dict:
        return self.group([("edit", {"op": op, **fields})])

    def write_log(self) -> None:
        """``session-log.json`` (every command with its tick and result or error, as
        ``animesh session`` writes it) and ``session-script.json`` (the same commands at their
        times, a script ``animesh session --script`` replays headless)."""
        s = self.session
        write_json(self.log_path, {"studio": True, "dt": s.dt, "ticks": s.next_tick,
                                   "poses_sha256": s.poses_sha256(), "entries": s.entries}, indent=None)
        write_json(os.path.join(self.out, SCRIPT_NAME), script_of(s.entries), indent=None)

    # ------------------------------------------------------------------ time
    def advance(self, now: float) -> int:
        """Run the ticks due at wall-clock ``now`` (monotonic seconds) through the session's
        pacing policy (Session.frame: 120 a second whatever the frame rate, a stall's time
        beyond a quarter second dropped); at least one when something changed since the last
        drawn tick (so a frame never shows a stale skin). Returns the ticks run; the last one
        also skins for drawing."""
        s = self.session
        delta = 0.0 if self._last_now is None else now - self._last_now
        self._last_now = now
        if s.next_tick and s.loop.clock.due(delta) == 0:
            ran = 0
            if s.changes != self._drawn_changes:
                s.step(draw=True)
                self._after_tick()
                ran = 1
        else:
            ran = s.frame(delta, draw=True, after_tick=self._after_tick)
        if ran:
            self._drawn_changes = s.changes
        self._check_dwell()
        if self.autosave.due(s, now):
            self.autosave.save(s)
        return ran

    def _after_tick(self) -> None:
        if self.count_in_end is not None and self.session.time >= self.count_in_end - 1e-9:
            self.count_in_end = None
            self.command("record_start")

    @property
    def count_in_left(self) -> float | None:
        if self.count_in_end is None:
            return None
        return max(self.count_in_end - self.session.time, 0.0)

    # ------------------------------------------------------------------ files
    def open(self, path: str) -> dict:
        entry = self.command("load", {"target": path})
        if entry["ok"]:
            kept = (self.character.meta.get("session_root_motion") or {}).get("mode")
            if kept in ("off", "scale", "copy") and kept != self.root_motion:
                self.set_root_motion(kept)  # the project's own setting
            self.project_path = path if path.lower().endswith(".animesh") else None
            self._saved_marker = self._marker()
            self._groups.clear()
            self._redo_groups.clear()
            self.selected_joint = self.selected_take = None
            self.bind_pairs.clear()
            self.shown.clear()
            self.reset_view()
            self._playhead_home()
        return entry

    def _playhead_home(self) -> None:
        """A character just opened: the playhead stands at 0 until the person plays or
        records (a first take then starts at 0, not wherever the clock ran to)."""
        if self.timeline.playing:
            self.session.execute("pause", {})
        if self.playhead != 0.0:
            self.session.execute("seek", {"t_timeline": 0.0})
        self.write_log()

    def add(self, path: str, part: str | None = None) -> dict:
        return self.group([("add", {"target": path, **({"part": part} if part else {})})])

    def save(self, path: str | None = None) -> dict | None:
        path = path or self.project_path
        if not path:
            self.message, self.message_ok = "save: choose where (Save as)", False
            return None
        if not self._folder_ok("save", path):
            return None
        entry = self.command("save", {"path": path})
        if entry["ok"]:
            self.project_path = path
            self._saved_marker = self._marker()
        return entry

    def export(self, path: str) -> dict | None:
        if not self._folder_ok("export", path):
            return None
        return self.command("export", {"path": path})

    def _folder_ok(self, what: str, path: str) -> bool:
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            self.message, self.message_ok = f"{what} {path}: the folder {folder} does not exist", False
            return False
        if not os.access(folder, os.W_OK):
            self.message, self.message_ok = f"{what} {path}: the folder {folder} is not writable", False
            return False
        return True

    def undo(self) -> dict | None:
        """Undo the last action (all the edits one click sent); the message says what."""
        n = self._groups.pop() if self._groups else 1
        log = self.session.log
        labels = [lab for lab, _ in history(log)[:log.cursor][-n:]] if log is not None else []
        last = None
        for _ in range(n):
            last = self.command("undo")
            if not last["ok"]:
                break
        self._redo_groups.append(n)
        if last is not None and last["ok"]:
            self.message = f"undid {', '.join(reversed(labels)) or 'nothing'}"
        return last

    def redo(self) -> dict | None:
        """Redo the last undone action; the message says what."""
        n = self._redo_groups.pop() if self._redo_groups else 1
        log = self.session.log
        labels = [lab for lab, _ in history(log)[log.cursor:log.cursor + n]] if log is not None else []
        last = None
        for _ in range(n):
            last = self.command("redo")
            if not last["ok"]:
                break
        self._groups.append(n)
        if last is not None and last["ok"]:
            self.message = f"redid {', '.join(labels) or 'nothing'}"
        return last

    def jump_to(self, cursor: int) -> None:
        """Undo or redo until ``cursor`` edits are done (a click in the History panel)."""
        for _ in range(len(self.session.log.ops) + 1 if self.session.log is not None else 0):
            log = self.session.log
            if log.cursor == cursor:
                break
            entry = self.undo() if log.cursor > cursor else self.redo()
            if entry is None or not entry["ok"] or self.session.log is not log:
                break

    def history(self) -> list[tuple[str, bool]]:
        """(label, done) per edit of the project, oldest first (see app.studio.history)."""
        return history(self.session.log)

    # ------------------------------------------------------------------ edits from the viewport
    def cut(self, bone: str, at: float) -> dict:
        """Cut ``bone``; for CUT_FLASH_SECONDS the viewport shows the two halves in two tints."""
        ch = self.character
        before = {s[0] for s in ch.shapes()} if ch is not None else set()
        sk = ch.skeleton if ch is not None else None
        old = sk.names[shape_root(sk.parent, sk.index(bone))] if sk is not None and bone in sk.names else None
        entry = self.edit("cut", bone=bone, at=round(float(at), 4), time=self.playhead)
        if entry["ok"]:
            new = [s[0] for s in self.character.shapes() if s[0] not in before]
            halves = [r for r in [old] + new if r is not None]
            self.flash = (halves, self.session.time + CUT_FLASH_SECONDS)
        return entry

    def part_of(self, joint: str | None) -> list[int]:
        """Joint indices of the part rooted at ``joint`` (its sub-tree), [] if none."""
        ch = self.character
        if ch is None or joint is None or joint not in ch.skeleton.names:
            return []
        return list(ch.skeleton.subtree(ch.skeleton.index(joint)))

    def set_hidden(self, part: str, hidden: bool) -> None:
        """Hide or show ``part`` (its sub-tree) in the viewport: the studio's view only, no edit."""
        if hidden:
            self.hidden.add(part)
        else:
            self.hidden.discard(part)
        self.message, self.message_ok = f"{'hid' if hidden else 'showed'} {part}", True

    def flash_roots(self) -> list[str]:
        """The roots of a cut's halves while they are shown in two tints, else []."""
        if self.flash is None or self.session.time > self.flash[1]:
            self.flash = None
            return []
        return self.flash[0]

    def rename_joint(self, old: str, new: str) -> dict:
        """Rename a joint (a part, when it is the part's root); the selection and the hidden
        parts follow the name."""
        selected, hidden = self.selected_joint, set(self.hidden)
        entry = self.edit("rename", **{"from": old, "to": new})
        if entry["ok"]:
            if selected == old:
                self.selected_joint = new
            if old in hidden:
                self.hidden = (hidden - {old}) | {new}
        return entry

    def insert_node(self, bone: str, at: float) -> dict:
        return self.edit("insert_node", bone=bone, at=round(float(at), 4))

    def remove_node(self, node: str) -> dict:
        return self.edit("remove_node", node=node)

    def copy_part(self, part: str) -> dict | None:
        """Copy ``part`` as a new shape, set beside the character (to the right on screen) and
        selected: one action, one undo."""
        ch = self.character
        if ch is None or part not in ch.skeleton.names:
            self.message, self.message_ok = f"copy: no part {part!r}", False
            return None
        names = set(ch.skeleton.names)
        k = 2  # copy_, then copy2_, copy3_ ...
        while any(f"copy{k}_{n}" in names for n in ch.skeleton.names):
            k += 1
        prefix = "copy_" if not any(f"copy_{n}" in names for n in ch.skeleton.names) else f"copy{k}_"
        move = self._beside(part)
        cmds = [("edit", {"op": "copy", "part": part, "as": prefix})]
        if move is not None:
            cmds.append(("edit", {"op": "transform", "part": prefix + part, "move": move}))
        entry = self.group(cmds)
        if entry is not None and entry["ok"]:
            self.selected_joint = prefix + part
        return entry

    def _beside(self, part: str) -> list[float] | None:
        """A move (3,) that sets a copy of ``part`` beside it: along the screen's right, just
        past the right edge of the whole character."""
        jp = self.joint_positions()
        if jp is None:
            return None
        sk = self.character.skeleton
        pts = jp[np.asarray(sk.subtree(sk.index(part)), np.int64)]
        right = np.cross(self.view.direction, self.view.up)
        right /= max(np.linalg.norm(right), 1e-12)
        along, every = pts @ right, jp @ right
        span = float(np.ptp(every)) if len(jp) > 1 else 1.0
        # clear of the whole character, so the copy can be seen and grabbed on its own
        gap = max(float(every.max() - along.min()) + 0.1 * span, 1e-3)
        return [round(float(x), 5) for x in right * gap]

    def mirror_part(self, part: str) -> dict:
        return self.edit("mirror", part=part)

    def delete_part(self, part: str) -> dict:
        entry = self.edit("delete", part=part)
        if entry["ok"]:
            self.selected_joint = None
        return entry

    def merge(self, part: str, onto: str) -> dict:
        return self.edit("merge", part=part, onto=onto, time=self.playhead)

    def move_part(self, part: str, move) -> dict:
        return self.edit("transform", part=part, move=[round(float(x), 5) for x in move])

    def pose_bone(self, bone: str, world_turn: np.ndarray) -> dict | None:
        """Turn ``bone`` (named by its end joint) by the world rotation ``world_turn`` (4,) about
        its start joint: a ``pose`` of the start joint's modeling rotation."""
        ch = self.character
        if ch is None:
            return None
        sk = ch.skeleton
        b = sk.index(bone)
        p = int(sk.parent[b])
        if p < 0:
            self.message, self.message_ok = f"pose: {bone} is a shape root and ends no bone", False
            return None
        _, wr = pose_rows(self.session)
        pp = int(sk.parent[p])
        frame = quat.multiply(wr[pp] if pp >= 0 else quat.identity(), sk.rest_rotation[p])
        m = quat.multiply(quat.multiply(quat.conjugate(frame), quat.multiply(world_turn, frame)), ch.modeling[p])
        m = quat.normalize(m)
        return self.edit("pose", bone=bone, quat=[round(float(x), 7) for x in m])

    def sketch(self, points_world: np.ndarray, name: str = "sketch") -> dict | None:
        """A part from a stroke drawn on the plane through the camera's target, facing it."""
        pts = np.asarray(points_world, np.float64).reshape(-1, 3)
        if len(pts) < 8:
            self.message, self.message_ok = "sketch: draw a longer stroke (at least 8 points)", False
            return None
        d, up = self.view.direction, self.view.up
        axes = as_view([d, up]).matrix()
        xy = pts @ axes.T
        depth = float(self.view.target @ d)
        return self.edit("sketch", points=[[round(float(x), 5), round(float(y), 5)] for x, y in xy],
                         view={"direction": [float(x) for x in d], "up": [float(x) for x in up]},
                         depth=round(depth, 6), name=name)

    # ------------------------------------------------------------------ the camera
    def joint_positions(self) -> np.ndarray | None:
        """(J, 3) display positions of the character (the interpolated pose being drawn)."""
        if self.session.ce is None or self.character is None:
            return None
        return np.asarray(display_joints(self.session.world, self.session.ce), np.float64)

    def reset_view(self) -> None:
        """The character's own front camera if it has one, else the front view framed on it."""
        ch = self.character
        if ch is None:
            return
        cam = ch.meta.get("camera", {})
        if "eye" in cam and "target" in cam:
            self.view = OrbitView(target=cam["target"])
            off = np.asarray(cam["eye"], np.float64) - np.asarray(cam["target"], np.float64)
            self.view.distance = float(np.linalg.norm(off))
            self.view.look_along(-off)
        else:
            self.view = OrbitView(np.zeros(3))
            self.frame_all()

    def frame_all(self) -> None:
        ch = self.character
        if ch is None:
            return
        pts = ch.skin.vertices if ch.skin is not None and ch.skin.vertex_count else character_positions(ch)
        jp = self.joint_positions()
        self.view.frame(np.concatenate([np.asarray(pts, np.float64), jp]) if jp is not None else pts, self.aspect)

    def suggested_view(self) -> None:
        """Look from the view that shows the character's skeleton best (then frame it);
        matching, when on, ranks through it."""
        ch = self.character
        if ch is None:
            return
        v, score = suggest_view(character_positions(ch), ch.skeleton.parent)
        self.view.look_along(v.direction)
        self.frame_all()
        self.message, self.message_ok = f"suggested view: shows {100 * score:.0f}% of the bone lengths", True
        self.view_changed()

    def shape_of(self, joint: int) -> str:
        return self.character.skeleton.names[shape_root(self.character.skeleton.parent, joint)]

    def finish(self) -> None:
        """The studio closes: the source, a last log, the autosave in flight."""
        self.write_log()
        self.session.close()
        self.autosave.finish()


