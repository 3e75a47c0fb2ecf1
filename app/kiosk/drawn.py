"""The drawn creatures on the kiosk's stage ("draw it, then be it"): a finished drawing of the
station (app.kiosk.drawing) becomes a rigged creature by the sketch modelling, as the session's
own ``sketch`` edits (so its log says how it was made), built off the frame loop in a kiosk that
runs in real time (a simulated one builds it in the frame, so it replays the same); it joins the
stage, the next child gets it, and it stays for the day.
"""
from __future__ import annotations

import datetime
import logging
import os
import threading
import time
from types import SimpleNamespace

import numpy as np

from animesh.app.kiosk.director import Stage
from animesh.app.kiosk.drawing import PART_COLOURS, DrawingStation
from animesh.app.kiosk.stage import KioskSession

log = logging.getLogger("animesh.kiosk")


def sketch_creature(session, outlines: list[np.ndarray]) -> str:
    """Make the creature on an empty ``session`` from ``outlines`` (each (N, 2) metres in the
    front view, the body first) by its ``sketch`` edits: the body, then each part merged onto
    it, hung from the body's root joint. Returns "" when it is made, else the error of the edit
    that refused."""
    for i, pts in enumerate(outlines):
        args = {"op": "sketch", "view": "front", "name": "body" if i == 0 else f"part{i}",
                "points": [[round(float(x), 4), round(float(y), 4)] for x, y in pts],
                "color": [round(v / 255.0, 3) for v in (PART_COLOURS[i % len(PART_COLOURS)])]}
        if i:
            # The root, not the nearest joint: a round body is two joints either side of its
            # middle, and matching roots a creature at whichever is nearer the middle — by a
            # hair of the child's drawing. Arms hung from the other one would turn at the
            # body's root on the way there, and no child's pose could pick them.
            sk = session.character.skeleton
            args["onto"] = sk.names[sk.roots()[0]]
        entry = session.execute("edit", args)
        if not entry["ok"]:
            return str(entry["error"])
    return ""


def fast_forward(session, tick: int) -> None:
    """Start a fresh session at ``tick`` (the other creatures' tick) instead of simulating
    every tick from 0 to there (an empty creature has nothing to simulate; a day's kiosk time
    is millions of ticks): tick 0 runs, then the session's counter and the engine's clock move
    on together, before any command."""
    session.step()
    if tick > session.next_tick:
        clock = session.loop.clock
        clock.tick = tick - 1
        clock.time = clock.tick * clock.dt
        session._ticks = tick


DRAWN_PREFIX = "drawn-"  # a drawn creature's name: the prefix and its number of the day


def drawn_creature_cfg(kiosk_cfg, name: str, path: str):
    """The ``[[creature]]``-like settings of a drawn creature saved at ``path``."""
    return SimpleNamespace(name=name, target=path, performers=kiosk_cfg.kiosk.performers,
                           drive=kiosk_cfg.draw.drive, extend=False, attract_stream="", attract_bind=[], drawn=True)


def _forget(path: str) -> None:
    """Remove a drawn creature's file; one that will not go is logged, never an error."""
    try:
        os.remove(path)
    except FileNotFoundError:
        pass
    except OSError as e:
        log.warning("drawn creature %s: cannot remove it: %s", path, e.strerror or e)


class DrawnCreatures:
    """The drawn creatures of today on ``kiosk``'s stage: made from a finished drawing
    (:meth:`add`), saved as ``state_dir/drawn/DATE-N.animesh`` and, after a restart on the same
    day, loaded again (:meth:`load_today`); at most ``[draw] keep`` at once, the oldest (without
    a child on it) goes, and its file with it. Files of other days go at the start: the folder
    never holds more than the creatures on the stage (a kiosk runs for months)."""

    def __init__(self, kiosk, station: DrawingStation) -> None:
        self.kiosk = kiosk
        self.cfg = kiosk.cfg.draw
        self.station = station
        self.folder = os.path.join(kiosk.cfg.state_dir, "drawn")
        self.made = 0
        self.refused = 0
        self.day = self._today()
        self._job = None  # a drawing being made into a creature off the frame loop

    @staticmethod
    def _today() -> str:
        return datetime.date.fromtimestamp(time.time()).isoformat()

    def _session(self, name: str) -> KioskSession:
        session = KioskSession(self.kiosk.people, name=name, on_entry=lambda s, e: self.kiosk.logs.session(s.name, e))
        st = self.kiosk.cfg.stage  # a drawn creature walks with its child as the others do
        session.execute("stage", {"root_motion": st.root_motion, "half_width": st.half_width})
        return session

    def saved_today(self) -> list[str]:
        """Today's saved drawings, oldest first."""
        if not os.path.isdir(self.folder):
            return []
        day = self._today()
        found = []
        for f in os.listdir(self.folder):
            stem, ext = os.path.splitext(f)
            head, _, n = stem.rpartition("-")
            if ext == ".animesh" and head == day and n.isdigit():
                found.append((int(n), os.path.join(self.folder, f)))
        return [p for _, p in sorted(found)]

    def load_today(self) -> list[Stage]:
        """Stages for today's saved drawings (the newest ``keep``), at the configured creatures'
        tick; an unreadable one is logged and left out."""
        top = max(s.session.next_tick for s in self.kiosk.stages)
        stages = []
        wanted = self.saved_today()[-self.cfg.keep:]
        if os.path.isdir(self.folder):
            for f in os.listdir(self.folder):
                path = os.path.join(self.folder, f)
                if f.endswith(".animesh") and path not in wanted:
                    _forget(path)
        for path in wanted:
            name = DRAWN_PREFIX + os.path.splitext(os.path.basename(path))[0].rpartition("-")[2]
            session = self._session(name)
            entry = session.execute("load", {"target": path})
            if not entry["ok"]:
                log.warning("drawn creature %s: %s: left out", path, entry["error"])
                session.close()
                continue
            session.own_takes = 0  # a drawing comes with no takes: any it has are children's
            fast_forward(session, top)
            stages.append(Stage(name, session, drawn_creature_cfg(self.kiosk.cfg, name, path)))
        if stages:
            log.info("drawn creatures of today back on the stage: %s", ", ".join(s.name for s in stages))
        return stages

    def new_day(self) -> None:
        """After midnight, yesterday's drawn creatures leave the stage (each as soon as no child
        is on it) and their files go: a drawing stays for the day it was drawn."""
        today = self._today()
        if today == self.day:
            return
        performers = list(self.kiosk.director.performers.values())
        old = [s for s in self.kiosk.stages if getattr(s.cfg, "drawn", False)
               and not any(p.stage is s for p in performers)
               and not os.path.basename(s.cfg.target).startswith(today + "-")]
        for s in old:
            self.kiosk.stages.remove(s)
            s.session.close()
            _forget(s.cfg.target)
            log.info("drawn creature %s: a drawing of yesterday leaves the stage", s.name)
        if not any(getattr(s.cfg, "drawn", False) and not os.path.basename(s.cfg.target).startswith(today + "-")
                   for s in self.kiosk.stages):
            self.day = today

    def pointer(self, events: list[tuple[str, float, float]], now: float) -> None:
        """The mouse (or touch) events of a frame, in frame pixels."""
        st = self.station
        for kind, x, y in events:
            what = st.pointer(kind, x, y, now, self.kiosk.director.screen)
            if what == "open":
                self.kiosk.director.drawing_opened(now)
            elif what == "refused":
                self.refused += 1
                self.kiosk.director.events({"t": round(now, 3), "event": "drawing_refused", "why": st.refusal})
            elif what == "done":
                self.add([st.metres(s) for s in st.strokes], now, wait=self.kiosk.bridge is not None)

    def update(self, now: float) -> None:
        """Once a frame: a new day's clearing, a creature whose making has finished put on the
        stage (or its drawing refused)."""
        self.new_day()
        job = self._job
        if job is not None and job.done.is_set():
            self._job = None
            self._place(job, now)

    def add(self, outlines: list[np.ndarray], now: float, wait: bool = True) -> str:
        """Make a creature of ``outlines`` (metres, the body first) and put it on the stage.
        ``wait``: in this frame; else on a thread (a second or so of modelling must not stop
        the frame loop; its watchdog would end the kiosk), placed by :meth:`update` once done.
        Returns "" or, when waited for, why it could not be made (logged, nothing on the stage
        changes)."""
        used = {int(p.rpartition("-")[2].split(".")[0]) for p in self.saved_today()}
        k = len(DRAWN_PREFIX)
        used |= {int(s.name[k:]) for s in self.kiosk.stages if s.name[k:].isdigit() and s.name.startswith(DRAWN_PREFIX)}
        n = max(used, default=0) + 1
        name = f"{DRAWN_PREFIX}{n}"
        # The session is the job's alone until it is placed: nothing else touches its World.
        job = SimpleNamespace(name=name, session=self._session(name), outlines=outlines, why="",
                              path=os.path.join(self.folder, f"{self._today()}-{n}.animesh"),
                              tick=max(s.session.next_tick for s in self.kiosk.stages), done=threading.Event())
        self.station.making = True
        if wait:
            self._build(job)
            self._place(job, now)
            return job.why
        self._job = job
        threading.Thread(target=self._build, args=(job,), name="animesh-kiosk-drawn", daemon=True).start()
        return ""

    def _build(self, job) -> None:
        """The modelling and the save, on whatever thread: touches only the job's session."""
        try:
            fast_forward(job.session, job.tick)
            job.why = sketch_creature(job.session, job.outlines)
            if not job.why:
                os.makedirs(self.folder, exist_ok=True)
                saved = job.session.execute("save", {"path": job.path})
                if not saved["ok"]:
                    log.warning("drawn creature %s: not saved: %s", job.name, saved["error"])
        except Exception as e:  # a bug in the modelling must not take the kiosk down: the child draws again
            log.exception("drawn creature %s: making it failed", job.name)
            job.why = f"{type(e).__name__}: {e}"
        finally:
            job.done.set()

    def _place(self, job, now: float) -> None:
        """On the frame loop: the made creature joins the stage (or the drawing is refused)."""
        st = self.station
        session = job.session
        if job.why:
            self.refused += 1
            log.warning("a drawing could not become a creature: %s", job.why)
            self.kiosk.director.events({"t": round(now, 3), "event": "drawing_refused", "why": job.why})
            session.close()
            st.making = False
            st.refuse("failed", now)
            return
        session.own_takes = 0
        self.made += 1
        stage = Stage(job.name, session, drawn_creature_cfg(self.kiosk.cfg, job.name, job.path))
        self._make_room()
        self.kiosk.stages.append(stage)
        st.close()
        self.kiosk.director.add_stage(stage, now, parts=len(job.outlines),
                                      joints=session.character.skeleton.joint_count)

    def _make_room(self) -> None:
        stages = self.kiosk.stages
        performers = list(self.kiosk.director.performers.values())
        drawn = [s for s in stages if getattr(s.cfg, "drawn", False)]
        while len(drawn) >= self.cfg.keep:
            old = next((s for s in drawn if not any(p.stage is s for p in performers)), None)
            if old is None:
                return
            drawn.remove(old)
            stages.remove(old)
            old.session.close()
            _forget(old.cfg.target)

    def status(self) -> dict:
        st = self.station
        return {"open": st.active, "strokes": len(st.strokes), "refusal": st.refusal, "making": st.making,
                "made": self.made, "refused": self.refused}
