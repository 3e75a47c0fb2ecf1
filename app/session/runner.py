"""Running a session script: commands at their times, one tick at a time, headless and
deterministic (as fast as the CPU goes) or paced by the wall clock (``realtime``, for live
devices); an optional GIF of what a viewer would see; autosave for crash safety.

A command with time ``t`` runs before the first tick at or after ``t``. The session ends after
its last command (or at ``end``). Autosave writes ``autosave.animesh`` into the output folder,
atomically, every :data:`AUTOSAVE_SECONDS` of wall-clock time while something changed and every
:data:`AUTOSAVE_RECORDING_SECONDS` while a take is being recorded (the take so far is saved as a
take), so a SIGKILL loses at most that much of a take; ``animesh session --recover DIR`` opens it.
"""
from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field

from animesh.app.gif import write_animation
from animesh.app.session.core import Session
from animesh.app.session.script import Command
from animesh.engine.fileio import write_json
from animesh.scenes.project import save_project
from animesh.systems.layout import display_joints, skinned_mesh
from animesh.systems.render.renderer import Camera, Renderer

AUTOSAVE_SECONDS = 5.0
AUTOSAVE_RECORDING_SECONDS = 1.0
AUTOSAVE_NAME = "autosave.animesh"
AUTOSAVE_LOG = "autosave-log.json"


@dataclass
class GifRecorder:
    """Frames of the session as a viewer would see them, every ``every`` ticks."""

    fps: float = 20.0
    width: int = 480
    height: int = 360
    frames: list = field(default_factory=list)
    renderer: Renderer | None = None

    def every(self, dt: float) -> int:
        return max(int(round(1.0 / (self.fps * dt))), 1)

    def draw(self, session: Session, text: str | None) -> None:
        ch = session.character
        if ch is None or ch.skin is None:
            return
        if self.renderer is None:
            self.renderer = Renderer(self.width, self.height, headless=True, antialias="msaa")  # offline: quality
        cam = ch.meta.get("show_camera", ch.meta.get("camera", {}))
        camera = (Camera(eye=cam["eye"], target=cam["target"], up=cam.get("up", (0, 1, 0)),
                         aspect=self.width / self.height) if "eye" in cam else None)
        v, n = skinned_mesh(session.world, session.ce)
        jp = display_joints(session.world, session.ce)
        self.frames.append(self.renderer.render(v, n, ch.skin.triangles, jp, ch.skeleton.parent, camera,
                                                colors=ch.skin.colors, overlay_scale=0.35, text=text))

    def write(self, folder: str) -> dict:
        if not self.frames:
            return {}
        gif, sheet = write_animation(folder, "session", self.frames, self.fps)
        return {"gif": str(gif), "png": str(sheet), "gif_frames": len(self.frames)}


def status_text(session: Session) -> str:
    """The line over each GIF frame: time, playhead, takes, what is live or recording."""
    tl = session.timeline
    ch = session.character
    link = session.link
    live = ", ".join(f"{t[0]}..{t[-1]}" for t in link.targets if t) if link is not None else ""
    state = "REC " if session.recording else ("play" if tl.playing else "pause")
    return (f"t {session.time:5.2f} s  {state} {tl.playhead:5.2f} s  takes {len(ch.takes) if ch else 0}"
            + (f"\nlive: {live}" if live else ""))


class Autosave:
    """Writes the session's project into ``folder`` when due (see the module docstring), on a
    writer thread: the loop only takes the snapshot (characters and ops are never changed once
    made, and the take so far is copied), so an autosave never holds up a frame. A save still
    being written when the next falls due makes that one wait its turn (it is skipped)."""

    def __init__(self, folder: str | None) -> None:
        self.folder = folder
        self.last_save = time.monotonic()
        self.saved_changes = 0
        self.count = 0
        self.error: str | None = None
        self._thread: threading.Thread | None = None

    def due(self, session: Session, now: float) -> bool:
        if self.folder is None or session.character is None:
            return False
        if session.recording:
            return now - self.last_save >= AUTOSAVE_RECORDING_SECONDS
        return session.changes != self.saved_changes and now - self.last_save >= AUTOSAVE_SECONDS

    def save(self, session: Session, wait: bool = False) -> None:
        if self._thread is not None and self._thread.is_alive():
            if not wait:
                return
            self._thread.join()
        log = session.partial_take_log()
        snapshot = (log.current, log, {"tick": session.next_tick, "entries": list(session.entries)})
        self.last_save = time.monotonic()
        self.saved_changes = session.changes
        self._thread = threading.Thread(target=self._write, args=snapshot, name="animesh-autosave", daemon=True)
        self._thread.start()
        if wait:
            self._thread.join()

    def _write(self, character, log, entries) -> None:
        try:
            save_project(os.path.join(self.folder, AUTOSAVE_NAME), character, log)
            write_json(os.path.join(self.folder, AUTOSAVE_LOG), entries)
            self.count += 1
        except Exception as e:  # a full disk must not stop the show: say so at the end
            self.error = f"{type(e).__name__}: {e}".splitlines()[0]

    def finish(self) -> None:
        """Wait for a save in flight (the session is ending)."""
        if self._thread is not None:
            self._thread.join()


def run_commands(session: Session, commands: list[Command], gif: GifRecorder | None = None,
                 realtime: bool = False, autosave: Autosave | None = None, on_tick=None, on_command=None) -> int:
    """Run ``commands`` on ``session``; returns the ticks simulated. Scripted, tick by tick as
    fast as the CPU goes (``Session.step``); ``realtime``, frames paced by the wall clock
    through the session's pacing policy (``Session.frame``: a stall's time beyond a quarter
    second is dropped, not raced through). Either way a command runs between the ticks its
    time falls between. ``on_tick`` (session) is called after every tick (tests read poses
    there), ``on_command`` (entry) after every command."""
    every = gif.every(session.dt) if gif is not None else 0
    pending = list(commands)
    ended = False

    def run_due() -> bool:
        """The commands due before the next tick; True once the script is over."""
        nonlocal ended
        eps = 1e-9 * max(1.0, session.time)
        while not ended and pending and pending[0].t <= session.time + eps:
            c = pending.pop(0)
            entry = session.execute(c.do, c.args, t=c.t)
            if on_command is not None:
                on_command(entry)
            ended = c.do == "end"
        return ended or not pending

    def after_tick() -> bool:
        if on_tick is not None:
            on_tick(session)
        if autosave is not None:
            now = time.monotonic()
            if autosave.due(session, now):
                autosave.save(session)
        return run_due()

    done = run_due()
    if not realtime:
        while not done:
            draw = gif is not None and session.next_tick % every == 0
            session.step(draw=draw)
            if draw:
                gif.draw(session, status_text(session))
            done = after_tick()
        return session.next_tick
    last = time.monotonic()
    while not done:
        now = time.monotonic()
        delta, last = now - last, now
        first, end = session.next_tick, int(round(session.frame_end(delta) / session.dt))
        draw = gif is not None and (end // every) * every >= first
        over = []

        def between() -> bool:
            if after_tick():
                over.append(True)
            return bool(over)
        session.frame(delta, draw=draw, after_tick=between)
        if draw and session.next_tick > first:
            gif.draw(session, status_text(session))
        done = bool(over)
        time.sleep(max(session.dt - session.loop.clock.accumulator, 0.0))
    return session.next_tick
