"""The kiosk: creatures, devices, rules, screen, logs, status and watchdog, put together.

:class:`Kiosk` builds one :class:`app.kiosk.stage.KioskSession` per ``[[creature]]`` (a creature
without takes first records one from its ``attract_stream``, through the same session
commands), one :class:`app.kiosk.people.BodyRoute` per ``[[device]]`` (or a simulated bridge),
the :class:`app.kiosk.director.Director`, and, when there is a screen, the display.

A frame: the sessions tick up to the frame's time (all creatures in step, 1/120 s ticks), the
director applies the rules, the display draws. :meth:`Kiosk.run` paces frames by the wall
clock (a frame that throws is logged and the next one tries again; one that keeps throwing, or
a loop that stops, ends the process with status 3 for the service to restart);
:meth:`Kiosk.run_simulated` runs a :class:`app.kiosk.visitors.VisitPlan` as fast as the CPU
goes, for the soak benchmark and the tests.
"""
from __future__ import annotations

import logging
import os
import signal
import threading
import time

import numpy as np
from PIL import Image

from animesh.app.audience.publish import Audience, kiosk_view
from animesh.app.kiosk.director import Director, Stage
from animesh.app.kiosk.display import Display
from animesh.app.kiosk.drawing import DrawingStation
from animesh.app.kiosk.drawn import DrawnCreatures
from animesh.app.kiosk.logs import KioskLogs
from animesh.app.kiosk.people import BodyRoute
from animesh.app.kiosk.replay import LogPlayer, replay_stage
from animesh.app.kiosk.service import STALL_EXIT, RunRecord, StallDetector
from animesh.app.kiosk.stage import KioskSession
from animesh.app.kiosk.status import StatusServer
from animesh.app.kiosk.visitors import SimulatedBridge, VisitPlan
from animesh.engine.errors import UserError
from animesh.engine.fileio import read_json, write_json
from animesh.scenes.loaders import load_stream

log = logging.getLogger("animesh.kiosk")

STATUS_EVERY = 0.5    # seconds between status snapshots
SCREENSHOT_AFTER = 0.8  # a screen is photographed this long after it appears (--screenshots)


class Kiosk:
    """See the module docstring. ``plan``: simulated visitors instead of the configured
    devices; ``window``: try to show the frames; ``draw``: compose frames at all (a soak may
    not); ``status``/``watchdog``: start the endpoint and the stall detector; ``screenshots``:
    a folder for one PNG of each screen; ``stall_at``: seconds after opening when the frame
    loop hangs (to check the watchdog and the service); ``lazy``: draw only the frames a
    screenshot wants (an accelerated run); ``replay``: creature name → the session log entries
    of an earlier run, played back instead of the director's rules (app.kiosk.replay)."""

    def __init__(self, cfg, plan: VisitPlan | None = None, window: bool = True, draw: bool = True,
                 status: bool = True, watchdog: bool = True, screenshots: str | None = None,
                 stall_at: float | None = None, stderr: bool = True, lazy: bool = False,
                 replay: dict | None = None) -> None:
        self.cfg = cfg
        os.makedirs(cfg.state_dir, exist_ok=True)
        self.logs = KioskLogs(cfg.state_dir, cfg.log.file, cfg.log.max_bytes, cfg.log.backups, stderr=stderr)
        self.record = RunRecord(cfg.state_dir)
        log.info("kiosk starting (config %s, pid %d)%s", cfg.path, os.getpid(),
                 f"; last restart: {self.record.last_restart['why']}" if self.record.last_restart else "")
        if getattr(cfg, "empty", False):
            log.warning("config %s sets no key: every key is at its default", cfg.path)
        self.started = time.monotonic()
        self.now = 0.0          # kiosk time: the sessions' time after the last frame
        self.tick_time = 0.0    # the device clock of a simulation: the tick being simulated
        self.frames = 0
        self.frame_errors = 0
        self.slow_frames = 0
        self.frame_seconds: list[float] = []
        self.plan = plan
        self.lazy = lazy
        self._draw_once = False
        self.stall_at = stall_at
        self.screenshots = screenshots
        self._shot_due: dict[str, float] = {}
        self._stop = False
        self._last_status = -np.inf
        self.takes_dir = os.path.join(cfg.state_dir, "takes")
        far = cfg.kiosk.far_metres
        if plan is not None:
            bridge = SimulatedBridge(plan)
            bridge.open()
            d = cfg.devices[0]
            self.routes = [BodyRoute(0, "simulated-osceleton", nap_after=d.nap_after_seconds,
                                     reconnect=d.reconnect_seconds, far=far, now_fn=self._now,
                                     device_clock=self._device_clock, source=bridge, near=cfg.kiosk.near_metres)]
        else:
            self.routes = [BodyRoute(i, d.route, d.port, d.listen, d.nap_after_seconds, d.reconnect_seconds, far,
                                     now_fn=self._now, near=cfg.kiosk.near_metres) for i, d in enumerate(cfg.devices)]
        self.bridge = self.routes[0].source if plan is not None else None
        self.replay = replay
        self.stages = [self._stage(c) if replay is None else replay_stage(self, c, replay.get(c.name, []))
                       for c in cfg.creatures]
        self.drawn = None  # the drawing station and today's drawn creatures ([draw] enabled)
        if replay is None and draw and cfg.draw.enabled:
            self.drawn = DrawnCreatures(self, DrawingStation(cfg.screen.width, cfg.screen.height,
                                                             cfg.draw.timeout_seconds))
            self.stages += self.drawn.load_today()
        self._align()
        self.now = self.opened = self.stages[0].session.time
        if replay is None:
            self.director = Director(cfg, self.stages, self.routes, events=self._event)
            for st in self.stages:
                self.director.enter_attract(st, self.now)
        else:
            self.director = LogPlayer(self, replay)
        self.display = None
        if draw:
            sc = cfg.screen
            self.display = Display(sc.width, sc.height, window, sc.fullscreen, sc.exit_keys, sc.invitation,
                                   pointer=self.drawn is not None)
        if self.drawn is not None:
            self.director.drawing = self.display.drawing = self.drawn.station
        self.director.update(self.now)
        self.status = None
        if status and cfg.status.listen is not None:
            self.status = StatusServer(*cfg.status.listen)
            self.status.start()
            self._publish(force=True)
        self.audience = Audience(cfg.audience.listen) if cfg.audience.listen is not None else None
        self.watchdog = StallDetector(cfg.watchdog.stall_seconds, self.record) if watchdog else None

    # ------------------------------------------------------------------ building
    def _now(self) -> float:
        return self.now

    def _device_clock(self) -> float:
        return self.tick_time

    def people(self, key: str):
        """The Source a session attaches for person ``key`` (KeyError if nobody has that key)."""
        for r in self.routes:
            p = r.persons.get(key)
            if p is not None:
                return p.feed(self._device_clock if self.plan is not None else None)
        raise KeyError(key)

    def _saved_takes(self, name: str) -> tuple[str, str]:
        return (os.path.join(self.takes_dir, f"{name}.animesh"), os.path.join(self.takes_dir, f"{name}.json"))

    def _stage(self, c) -> Stage:
        session = KioskSession(self.people, name=c.name, on_entry=lambda s, e: self.logs.session(s.name, e))
        project, meta = self._saved_takes(c.name)
        saved = self.cfg.kiosk.record and os.path.isfile(project) and os.path.isfile(meta)
        entry = session.execute("load", {"target": project if saved else c.target})
        if not entry["ok"] and saved:
            log.warning("creature %s: saved takes unreadable (%s): starting from %s", c.name, entry["error"], c.target)
            saved = False
            entry = session.execute("load", {"target": c.target})
        if not entry["ok"]:
            raise UserError(f"creature {c.name}: {entry['error']}")
        st = self.cfg.stage
        session.execute("stage", {"root_motion": st.root_motion, "half_width": st.half_width})
        if saved:
            try:
                session.own_takes = int(read_json(meta).get("own_takes", 0))
            except Exception:
                session.own_takes = 0
        elif not session.character.takes and c.attract_stream:
            self._attract_take(session, c)
            session.own_takes = len(session.character.takes)
        else:
            session.own_takes = len(session.character.takes)
        log.info("creature %s: %d joints, %d takes", c.name, session.character.skeleton.joint_count,
                 len(session.character.takes))
        return Stage(c.name, session, c)

    def _attract_take(self, session: KioskSession, c) -> None:
        """Record the attract stream on the creature as its first take (session commands, so the
        log says how it was made)."""
        def run(do, args=None):
            e = session.execute(do, args or {})
            if not e["ok"]:
                raise UserError(f"creature {c.name}: attract stream: {do}: {e['error']}")
            return e
        try:
            clip = load_stream(c.attract_stream)
        except UserError as e:
            raise UserError(f"creature {c.name}: attract_stream {c.attract_stream!r}: {e}") from None
        run("source", {"stream": c.attract_stream, "root_motion": "off"})
        pairs = list(c.attract_bind) or [",".join(s) + "=" + ",".join(t) for s, t in session.character.default_binds]
        if pairs:
            run("bind", {"pairs": pairs})
        else:
            session.step()
            session.step()
            run("match")
            run("select")
        run("record_start")
        for _ in range(int(np.ceil(clip.duration / session.dt))):
            session.step()
        run("record_stop")
        run("release")

    def _align(self) -> None:
        """All creatures' sessions at the same tick (attract takes took some)."""
        top = max(st.session.next_tick for st in self.stages)
        for st in self.stages:
            while st.session.next_tick < top:
                st.session.step()

    # ------------------------------------------------------------------ events
    def _event(self, event: dict) -> None:
        self.logs.state(event)
        if event.get("event") == "screen" and self.screenshots:
            self._shot_due.setdefault(event["screen"], self.now + SCREENSHOT_AFTER)
        if event.get("event") == "take" and self.cfg.kiosk.record:
            self._save_takes(event.get("creature"))

    def _save_takes(self, name: str) -> None:
        st = next((s for s in self.stages if s.name == name), None)
        if st is None:
            return
        if getattr(st.cfg, "drawn", False):
            # A drawn creature keeps its takes in its own file: they go with it.
            st.session.execute("save", {"path": st.cfg.target})
            return
        os.makedirs(self.takes_dir, exist_ok=True)
        project, meta = self._saved_takes(name)
        st.session.execute("save", {"path": project})
        write_json(meta, {"own_takes": st.session.own_takes})

    # ------------------------------------------------------------------ frames
    def frame(self, wall_delta: float) -> str:
        """Advance every creature by ``wall_delta`` seconds under the sessions' one pacing
        policy (Session.frame: a stall's time beyond a quarter second is dropped and counted),
        apply the rules, draw."""
        if self.stall_at is not None and self.now - self.opened >= self.stall_at:
            log.warning("--test-stall: the frame loop hangs now (kiosk time %.1f s)", self.now)
            while True:
                time.sleep(3600)
        sessions = [st.session for st in self.stages]
        s0 = sessions[0]
        end = s0.frame_end(wall_delta)  # the time this frame's last tick reaches
        ticks = end >= s0.time - 1e-9
        self.tick_time = end
        if self.bridge is not None:  # a simulation: the children's frames up to that tick
            self.bridge.feed(end)
        draw = self.display is not None and (not self.lazy or self._draw_once
                                             or any(end + s0.dt >= at for at in self._shot_due.values()))
        self._draw_once = False
        for s in sessions:
            s.frame(wall_delta, draw=draw and ticks)
        self._align()  # every creature at the same tick, whatever rounding did
        self.now = s0.time
        if self.drawn is not None:
            self.drawn.pointer(self.display.pointer_events(), self.now)
            self.drawn.update(self.now)
        screen = self.director.update(self.now)
        if self.audience is not None:
            self.audience.publish(*kiosk_view(self.director, self.stages))
        if draw:
            self.display.draw(self.director, self.now)
            self._photograph()
        self.frames += 1
        return screen

    def draw_next(self) -> None:
        """Draw the next frame even when ``lazy``."""
        self._draw_once = True

    def _photograph(self) -> None:
        for name, at in list(self._shot_due.items()):
            if self.now >= at and self.director.screen == name:
                os.makedirs(self.screenshots, exist_ok=True)
                path = os.path.join(self.screenshots, f"{name}.png")
                if not os.path.exists(path):
                    Image.fromarray(self.display.frame).save(path)
                    log.info("screenshot of %s: %s", name, path)
                self._shot_due[name] = np.inf
            elif self.director.screen != name and at != np.inf:
                del self._shot_due[name]

    def snapshot(self) -> dict:
        """What the status endpoint serves."""
        fs = np.asarray(self.frame_seconds[-600:], np.float64) * 1e3
        return {"uptime_s": round(time.monotonic() - self.started, 1), "started": self.record.started,
                "kiosk_time_s": round(self.now, 2), **self.director.status(self.now),
                "faults": list(self.logs.faults), "last_restart": self.record.last_restart,
                "restarts": self.record.restarts, "frames": self.frames, "frame_errors": self.frame_errors,
                "frame_ms_p50": round(float(np.median(fs)), 2) if fs.size else None,
                "frame_ms_max": round(float(fs.max()), 2) if fs.size else None,
                "logs": self.logs.sizes(), "log_bound_bytes": self.logs.bound(),
                "backend": self.display.renderer.backend if self.display is not None else None,
                "pointer_visible": bool(self.display is not None and self.display.window is not None
                                        and self.display.window.pointer_visible),
                **({"drawing": self.drawn.status()} if self.drawn is not None else {})}

    def _publish(self, force: bool = False) -> None:
        if self.status is None:
            return
        mono = time.monotonic()
        if force or mono - self._last_status >= STATUS_EVERY:
            self._last_status = mono
            self.status.publish(self.snapshot())

    def _one(self, wall_delta: float) -> bool:
        t0 = time.perf_counter()
        try:
            self.frame(wall_delta)
            ok = True
        except Exception as e:  # never a traceback on screen: log it, the next frame tries again
            self.frame_errors += 1
            log.exception("frame failed: %s", e)
            ok = False
        dt = time.perf_counter() - t0
        self.frame_seconds.append(dt)
        if len(self.frame_seconds) > 4096:
            del self.frame_seconds[:2048]
        if dt > self.cfg.watchdog.stall_seconds:
            self.slow_frames += 1
        return ok

    def run(self, seconds: float | None = None) -> int:
        """Frames paced by the wall clock until the exit chord (or ``seconds``, or SIGTERM);
        returns the exit status."""
        period = 1.0 / self.cfg.screen.fps
        start_mono = last = time.monotonic()
        last_good = start_mono
        why, code = "stopped by the exit keys", 0
        if self.watchdog is not None:
            self.watchdog.start()
        old = signal.signal(signal.SIGTERM, self._on_term) if _main_thread() else None
        try:
            while not self._stop:
                mono = time.monotonic()
                wall_delta, last = mono - last, mono
                if self._one(wall_delta):
                    last_good = time.monotonic()
                elif time.monotonic() - last_good > self.cfg.watchdog.stall_seconds:
                    why, code = "frames kept failing (see the log)", STALL_EXIT
                    log.error("%s for %.1f s: exiting with status %d", why, time.monotonic() - last_good, code)
                    break
                if self.watchdog is not None:
                    self.watchdog.beat()
                self._publish()
                if self.display is not None and self.display.exit_requested:
                    break
                if seconds is not None and time.monotonic() - start_mono >= seconds:
                    why = f"ran the {seconds:g} s asked for"
                    break
                spare = period - (time.monotonic() - mono)
                if spare > 0:
                    time.sleep(spare)
            if self._stop:
                why = "stopped by SIGTERM (the service manager)"
        except KeyboardInterrupt:
            why = "interrupted (ctrl+c)"
        finally:
            if old is not None:
                signal.signal(signal.SIGTERM, old)
            self.close(why, code)
        return code

    def _on_term(self, signum, frame) -> None:
        self._stop = True

    def run_simulated(self, seconds: float, on_frame=None) -> dict:
        """The plan's visitors for ``seconds`` of kiosk time, as fast as the CPU goes; ``on_frame
        (kiosk)`` after every frame. Returns the run's figures."""
        step = 1.0 / self.cfg.screen.fps
        end = self.now + seconds
        wall = time.perf_counter()
        while self.now < end - 1e-9:
            self._one(step)
            self._publish()
            if on_frame is not None:
                on_frame(self)
        return {"kiosk_seconds": round(self.now, 3), "wall_seconds": round(time.perf_counter() - wall, 3),
                "frames": self.frames, "frame_errors": self.frame_errors, "slow_frames": self.slow_frames}

    def close(self, why: str = "closed", code: int = 0) -> None:
        if self.watchdog is not None:
            self.watchdog.stop()
        log.info("kiosk ending: %s (status %d)", why, code)
        self.record.end(why, code)
        for st in self.stages:
            try:
                st.session.close()
            except Exception as e:
                log.warning("closing %s: %s", st.name, e)
        for r in self.routes:
            r.close()
        if self.status is not None:
            self.status.stop()
        if self.audience is not None:
            self.audience.close()
        if self.display is not None:
            self.display.close()
        self.logs.close()


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()
