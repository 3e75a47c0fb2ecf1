"""The kiosk's rules: who performs on which creature, what the screen shows, when it all goes
back to attract mode. Everything it changes in a creature goes through that creature's
session (:class:`app.kiosk.stage.KioskSession`) as a command, so the sessions' logs replay.

Once per frame, after the sessions ticked, :meth:`Director.update`:

1. updates the device routes (new bodies, bodies gone, devices down);
2. lets a performer not seen for ``grace_seconds`` go (their take, if recording is allowed,
   is kept; their part is free);
3. runs each choosing performer's :class:`app.kiosk.choosing.Chooser`: the cycle gesture skips
   the highlighted option, holding still for the dwell selects it (``take_part``);
4. gives each new body that is tracked well a creature (the one with the fewest performers
   that has room) and a colour of its own, up to ``performers`` at once;
5. sends a creature that had nobody for ``attract_after_seconds`` back to attract mode (its
   takes loop), and wakes one when it gets a performer (its takes pause);
6. gives each performer seen badly (too far, too near, half hidden) for
   ``come_closer_after_seconds`` a ``hint``: an overlay at the screen's edge, never a screen
   that hides their creature;
7. picks the screen: ``nap`` (every device is down), ``come_closer`` (nobody performs a part and
   every body there has been tracked badly or too far for ``come_closer_after_seconds``), ``together`` (two or more
   performers), ``performing``, ``choosing``, ``waiting`` (creatures awake, nobody there) or
   ``attract``.

A visit is the time between leaving attract mode and coming back to it. ``events(dict)``
receives every change worth a line in the state log.
"""
from __future__ import annotations

import datetime
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from animesh.app.kiosk.choosing import Chooser, Option
from animesh.app.kiosk.colours import material_colour, pick_colour
from animesh.engine.errors import UserError

log = logging.getLogger("animesh.kiosk")

SCREENS = ("attract", "waiting", "choosing", "performing", "together", "come_closer", "nap", "drawing")


def hex_colour(rgb) -> str:
    return "#%02x%02x%02x" % tuple(rgb)


@dataclass
class Stage:
    """A creature: its session, its ``[[creature]]`` config, whether it is in attract mode, and
    when its last performer left."""

    name: str
    session: object
    cfg: object
    attract: bool = False
    empty_since: float = 0.0
    recorded: set = field(default_factory=set)
    pending: list = field(default_factory=list)  # a replay's entries still to run


@dataclass
class Performer:
    """A child performing (or choosing) on a creature: ``id``, ``person`` (a Person),
    ``stage``, ``colour`` (r, g, b 0..255), ``chooser`` while choosing, ``option`` once chosen."""

    id: str
    person: object
    stage: Stage
    colour: tuple
    chooser: Chooser | None
    joined: float
    option: Option | None = None
    take_started: float | None = None
    hint: str = ""  # "far", "near" or "poor" while they are seen badly: an overlay, the creature stays

    @property
    def state(self) -> str:
        return "choosing" if self.option is None else "performing"


class Director:
    """See the module docstring. ``cfg``: the kiosk config; ``stages``: the creatures;
    ``routes``: the BodyRoutes; ``events``: called with each state-log event."""

    def __init__(self, cfg, stages: list[Stage], routes: list, events=None) -> None:
        self.cfg = cfg
        self.k = cfg.kiosk
        self.stages = stages
        self.routes = routes
        self.events = events or (lambda e: None)
        self.performers: dict[str, Performer] = {}
        self.screen = ""
        self.screen_since = 0.0
        self.visit_open = False
        self.visits = 0            # visits that came back to attract, in all
        self.visitors = 0          # children who performed, in all
        self.today = {"date": self._date(), "visits": 0, "visitors": 0}
        self.last_body = -np.inf
        self.errors = 0
        self.screens: dict[str, int] = {s: 0 for s in SCREENS}
        self._count = 0
        self._skip_people: dict[str, float] = {}
        self.drawing = None   # the drawing station (app.kiosk.drawing), with [draw] enabled
        self.prefer: Stage | None = None  # a creature just drawn: the next child to arrive gets it

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _date() -> str:
        return datetime.date.fromtimestamp(time.time()).isoformat()

    def _emit(self, now: float, event: str, **kw) -> None:
        self.events({"t": round(now, 3), "event": event, **kw})

    def _run(self, stage: Stage, do: str, args: dict | None = None) -> dict:
        entry = stage.session.execute(do, args or {})
        if not entry["ok"]:
            self.errors += 1
            log.warning("%s: %s %s: %s", stage.name, do, args or "", entry["error"])
        return entry

    def _people(self) -> dict[str, object]:
        return {k: p for r in self.routes for k, p in r.persons.items()}

    def assigned(self) -> set[str]:
        return {p.person.key for p in self.performers.values()}

    def _colour(self, stage: Stage) -> tuple:
        """A free colour that shows on ``stage``'s creature (app.kiosk.colours)."""
        used = {p.colour for p in self.performers.values()}
        return pick_colour(self.k.colours, used, material_colour(stage.session.character))

    # ------------------------------------------------------------------ the frame
    def update(self, now: float) -> str:
        """One frame of rules (see the module docstring); returns the screen."""
        self._roll_day(now)
        assigned = self.assigned()
        for r in self.routes:
            r.update(now, assigned)
        people = self._people()
        if any(p.present(now) for p in people.values()):
            self.last_body = now
        for pid, perf in list(self.performers.items()):
            seen = perf.person.seen
            if perf.person.key not in people or seen is None or now - seen > self.k.grace_seconds:
                self._leave(perf, now, "not seen for the grace period")
        for perf in list(self.performers.values()):
            if perf.chooser is not None:
                self._choose(perf, now)
            elif perf.take_started is not None and now - perf.take_started >= self.k.take_seconds:
                self._stop_take(perf.stage, perf, now)
        if self.drawing is None or not self.drawing.update(now):
            self._arrivals(people, now)  # nobody is given a creature while one is being drawn
        self._hints(now)
        self._recording(now)
        self._attract(now)
        self._set_screen(self._pick_screen(people, now), now)
        return self.screen

    def _roll_day(self, now: float) -> None:
        d = self._date()
        if d != self.today["date"]:
            self.today = {"date": d, "visits": 0, "visitors": 0}

    def _arrivals(self, people: dict, now: float) -> None:
        for k in [k for k in self._skip_people if k not in people]:
            del self._skip_people[k]  # they are gone: if they come back, they try again
        assigned = self.assigned()
        waiting = sorted((p for k, p in people.items() if k not in assigned and p.present(now) and p.quality == ""
                          and self._skip_people.get(k, -1.0) < (p.first_seen or 0.0)),
                         key=lambda p: p.first_seen or 0.0)
        for person in waiting:
            if len(self.performers) >= self.k.performers:
                return
            room = [s for s in self.stages
                    if sum(1 for p in self.performers.values() if p.stage is s) < s.cfg.performers]
            if not room:
                return
            stage = min(room, key=lambda s: (s is not self.prefer, sum(1 for p in self.performers.values()
                                                                        if p.stage is s)))
            if stage is self.prefer:
                self.prefer = None
            self._join(stage, person, now)

    def _join(self, stage: Stage, person, now: float) -> None:
        self._count += 1
        pid = f"p{self._count}"
        if stage.attract:
            self._wake(stage, now)
        if not self._run(stage, "join", {"performer": pid, "person": person.key})["ok"]:
            self._skip_people[person.key] = now
            return
        try:
            chooser = Chooser(stage.session, pid, person, stage.cfg.drive, self.k.dwell_seconds, self.k.still_metres,
                              self.k.cycle_gesture, self.k.step_metres, stage.cfg.extend, self.k.steady_seconds)
        except UserError as e:
            log.warning("%s: %s cannot play: %s", stage.name, person.key, e)
            self._run(stage, "leave", {"performer": pid})
            self._skip_people[person.key] = now
            return
        perf = Performer(pid, person, stage, self._colour(stage), chooser, now)
        self.performers[pid] = perf
        if not self.visit_open:
            self.visit_open = True
            self._emit(now, "visit_start")
        self.visitors += 1
        self.today["visitors"] += 1
        self._emit(now, "join", performer=pid, person=person.key, creature=stage.name, colour=hex_colour(perf.colour))

    def _choose(self, perf: Performer, now: float) -> None:
        act = perf.chooser.update(now)
        if act is None:
            return
        what, option = act
        stage = perf.stage
        if what == "cycle":
            self._run(stage, "cycle_part", {"performer": perf.id, "skip": option.key})
            self._emit(now, "cycle", performer=perf.id, skipped=option.tips)
            return
        entry = self._run(stage, "take_part", {"performer": perf.id, "pairs": option.pairs, "body": option.body})
        if not entry["ok"]:
            self._run(stage, "cycle_part", {"performer": perf.id, "skip": option.key})
            return
        perf.option, perf.chooser = option, None
        self._emit(now, "select", performer=perf.id, creature=stage.name, body=option.body, part=option.tips,
                   score=round(option.score, 4))

    def _hints(self, now: float) -> None:
        for perf in self.performers.values():
            p = perf.person
            hint = p.quality if p.quality and now - p.quality_since >= self.k.come_closer_after_seconds else ""
            if hint != perf.hint:
                perf.hint = hint
                self._emit(now, "hint", performer=perf.id, hint=hint or "none")

    def _leave(self, perf: Performer, now: float, why: str) -> None:
        stage = perf.stage
        if perf.take_started is not None:
            self._stop_take(stage, perf, now)
        self._run(stage, "leave", {"performer": perf.id})
        del self.performers[perf.id]
        if not any(p.stage is stage for p in self.performers.values()):
            stage.empty_since = now
        self._emit(now, "leave", performer=perf.id, creature=stage.name, why=why)

    def _recording(self, now: float) -> None:
        """With ``record`` on: each creature records one performer at a time, each performer at
        most once (one take per child, ``take_seconds`` at most)."""
        if not self.k.record:
            return
        for stage in self.stages:
            s = stage.session
            if s.recording:
                continue
            perf = next((p for p in self.performers.values() if p.stage is stage and p.option is not None
                         and p.id not in stage.recorded), None)
            if perf is None:
                continue
            stage.recorded.add(perf.id)
            end = s.character.timeline_end()
            self._run(stage, "seek", {"t_timeline": end + 0.5 if end > 0 else 0.0})
            if self._run(stage, "record_part", {"performer": perf.id})["ok"]:
                perf.take_started = now

    def _stop_take(self, stage: Stage, perf: Performer, now: float) -> None:
        perf.take_started = None
        entry = self._run(stage, "record_stop")
        if entry["ok"]:
            self._emit(now, "take", creature=stage.name, performer=perf.id, take=entry["result"].get("take"),
                       seconds=entry["result"].get("duration"))

    def _wake(self, stage: Stage, now: float) -> None:
        stage.attract = False
        self._run(stage, "pause")
        self._emit(now, "wake", creature=stage.name)

    def _attract(self, now: float) -> None:
        for stage in self.stages:
            busy = any(p.stage is stage for p in self.performers.values())
            if stage.attract or busy or now - max(stage.empty_since, self.last_body) < self.k.attract_after_seconds:
                continue
            self.enter_attract(stage, now)

    def enter_attract(self, stage: Stage, now: float) -> None:
        """Attract mode for one creature: keep its takes within bounds, then loop them from 0."""
        stage.attract = True
        stage.recorded.clear()
        s = stage.session
        if self.k.record and len(s.character.takes) - s.own_takes > self.k.keep_takes:
            self._run(stage, "keep_takes", {"count": self.k.keep_takes})
        self._run(stage, "seek", {"t_timeline": 0.0})
        self._run(stage, "loop", {"on": True})
        self._run(stage, "play")
        self._emit(now, "attract", creature=stage.name)

    # ------------------------------------------------------------------ the drawing station
    def drawing_opened(self, now: float) -> None:
        self._emit(now, "drawing")

    def add_stage(self, stage: Stage, now: float, **made) -> None:
        """A creature drawn at the station joins the stage (already in ``self.stages``): in
        attract mode like the others, the next child to arrive gets it."""
        self.prefer = stage
        stage.empty_since = now
        self.enter_attract(stage, now)
        self._emit(now, "drawn", creature=stage.name, **made)

    def _pick_screen(self, people: dict, now: float) -> str:
        if self.drawing is not None and self.drawing.active:
            return "drawing"
        if self.routes and all(r.down for r in self.routes):
            return "nap"
        there = [p for p in people.values() if p.present(now)]
        performing = any(p.option is not None for p in self.performers.values())
        if not performing and there and all(p.quality != "" and now - p.quality_since >=
                                                 self.k.come_closer_after_seconds for p in there):
            return "come_closer"
        n = len(self.performers)
        if n >= 2:
            return "together"
        if n == 1:
            return next(iter(self.performers.values())).state
        return "attract" if all(s.attract for s in self.stages) else "waiting"

    def _set_screen(self, screen: str, now: float) -> None:
        if screen == self.screen:
            return
        before, self.screen, self.screen_since = self.screen, screen, now
        self.screens[screen] += 1
        if screen == "attract" and self.visit_open:
            self.visit_open = False
            self.visits += 1
            self.today["visits"] += 1
            self._emit(now, "visit_end", visits=self.visits)
        reason = next((r.reason for r in self.routes if r.down), "") if screen == "nap" else ""
        self._emit(now, "screen", screen=screen, before=before, performers=len(self.performers),
                   **({"reason": reason} if reason else {}))

    # ------------------------------------------------------------------ for the technician
    def status(self, now: float) -> dict:
        return {"screen": self.screen, "screen_since": round(now - self.screen_since, 1),
                "performers": [{"id": p.id, "creature": p.stage.name, "state": p.state,
                                "colour": hex_colour(p.colour),
                                "part": p.option.tips if p.option is not None else None, "hint": p.hint,
                                "for_seconds": round(now - p.joined, 1)} for p in self.performers.values()],
                "visits_today": self.today["visits"], "visitors_today": self.today["visitors"],
                "visits": self.visits, "visitors": self.visitors, "visit_open": self.visit_open,
                "devices": [r.state() for r in self.routes],
                "creatures": [{"name": s.name, "attract": s.attract, "takes": len(s.session.character.takes),
                               "recording": s.session.recording} for s in self.stages],
                "command_errors": self.errors}
