"""The bodies the kiosk's devices track, and whether each device works.

A :class:`Person` is one tracked body as a Source (it passes its device's frames through and
notes when it last saw a body, how well, and its newest raw frame), so a session can drive a
creature with it while the kiosk keeps watching it. A :class:`BodyRoute` is one configured
device route: a Kinect bridge tracks several people (``bridge.people``, one Person each); any
other route (Leap, VMC, a serial rig, a recording) is one body, present while its frames show
one. The route also decides when the device is down ("taking a nap"): its listener cannot
open, its connection is lost, or a bridge went silent while a child stood in the middle of its
view and nobody said goodbye (``nap_after_seconds``); a route that is down is opened again every
``reconnect_seconds``, for ever.

Times: ``now`` is the kiosk's time (the sessions' time, seconds); ``device_clock()`` is what
devices are polled with (``time.monotonic`` live, the simulated time in a simulation).
"""
from __future__ import annotations

import logging

import numpy as np

from animesh.app.kiosk.bodies import CONFIDENT, body_map, device_range, in_middle, metres, middle_shown, tracking
from animesh.devices.live import EngineFeed
from animesh.devices.osc_kinect import OscKinectBridge
from animesh.devices.routes import make_route
from animesh.devices.source import CONNECTING, LIVE, LOST, STALLED

log = logging.getLogger("animesh.kiosk")

# What a state means when the device gave no reason of its own.
_STATE_WORDS = {CONNECTING: "waiting for the device's first frame", STALLED: "no new frame for a while",
                LOST: "the device stopped sending", "down": "the device cannot be opened"}
FORGET_AFTER = 30.0   # a person not seen this long (and not performing) is forgotten
SEEN_GRACE = 0.5      # a person seen within this long counts as present


class Person:
    """One tracked body (implements ``devices.source.Source`` by passing through ``inner``).

    ``key`` is stable while the device tracks them; ``first_seen`` / ``seen`` the kiosk times a
    body was first and last in a frame; ``quality`` "" (tracked well), "far" or "poor", since
    ``quality_since``; ``raw`` the newest raw frame; ``middle`` whether they stood mid-view in the
    newest frame that showed their body's root.
    ``single``: the device tracks one body, so a frame without a confident joint shows nobody."""

    def __init__(self, key: str, inner, now_fn, far: float, single: bool = False, near: float = 0.0) -> None:
        self.key = key
        self.inner = inner
        self.now_fn = now_fn
        self.far, self.near = float(far), float(near)
        self.single = single
        self.bmap = body_map(inner.topology)
        self.first_seen: float | None = None
        self.seen: float | None = None
        self.quality = "poor"
        self.quality_since = 0.0
        self.raw = None
        self.middle = False
        self.frames = 0
        self.created = 0.0
        self.t_engine_is_monotonic = getattr(inner, "t_engine_is_monotonic", False)

    @property
    def name(self) -> str:
        return self.key

    @property
    def topology(self):
        return self.inner.topology

    @property
    def status(self):
        return self.inner.status

    def open(self) -> None:
        self.inner.open()

    def close(self) -> None:
        """Closing is the route's business (the device outlives a visitor)."""

    def poll(self, now):
        frames = self.inner.poll(now)
        if frames:
            self.note(frames[-1])
            self.frames += len(frames)
        return frames

    def note(self, frame) -> None:
        if frame.positions is None:
            return
        pos, conf = metres(self.bmap, frame)
        if self.single and not np.any(conf >= CONFIDENT):
            return  # an empty frame: nobody in view
        t = self.now_fn()
        q = tracking(self.bmap, pos, conf, self.far, self.near)
        if q != self.quality:
            self.quality, self.quality_since = q, t
        self.first_seen = t if self.first_seen is None else self.first_seen
        self.seen = t
        self.raw = frame
        if middle_shown(self.bmap, conf):
            self.middle = in_middle(self.bmap, pos, conf)

    def present(self, now: float, within: float = SEEN_GRACE) -> bool:
        return self.seen is not None and now - self.seen <= within

    def feed(self, clock=None) -> object:
        """The Source a session attaches: live devices through an EngineFeed (dropouts held,
        One Euro smoothing); ``clock`` is the device clock (a simulation's own)."""
        if not self.t_engine_is_monotonic:
            return self
        return EngineFeed(self, clock=clock)


class BodyRoute:
    """One ``[[device]]`` of the config. ``persons`` maps a key to each Person tracked now
    (bridges: one per user; other routes: at most one); ``down`` and ``reason`` say whether the
    device works; ``faults`` counts what it reported as bad input.

    ``source``: an opened Source to use instead of opening ``spec`` (a simulated bridge);
    ``far``/``near``: metres where a body is too far/near (None: the device's own range)."""

    def __init__(self, index: int, spec: str, port=None, listen: str = "127.0.0.1", nap_after: float = 3.0,
                 reconnect: float = 5.0, far: float | None = None, now_fn=None, device_clock=None, source=None,
                 near: float | None = None) -> None:
        self.index, self.spec, self.port, self.listen = index, spec, port, listen
        self.nap_after, self.reconnect = float(nap_after), float(reconnect)
        self.near, self.far = device_range(spec, near, far)
        self.now_fn = now_fn
        self.device_clock = device_clock
        self.persons: dict[str, Person] = {}
        self.source = source
        self.down = False
        self.reason = ""
        self.down_since: float | None = None
        self.opened_at = -np.inf
        self.reopens = 0
        self.last_frame = -np.inf
        self.heard_at = -np.inf     # the last goodbye the bridge said (it is alive)
        self._farewells: set[str] = set()
        self._given = source is not None
        self._units_said = ""
        if source is None:
            self._open(0.0)

    @property
    def bridge(self) -> bool:
        return isinstance(self.source, OscKinectBridge)

    @property
    def faults(self) -> int:
        st = getattr(self.source, "status", None)
        return int(getattr(st, "faults", 0)) if st is not None else 0

    def _open(self, now: float) -> None:
        self.opened_at = now
        try:
            self.source = make_route(self.spec, self.port, self.listen)
            self.source.open()
        except Exception as e:  # a route that cannot even be made: down, try again later
            log.warning("device %s: cannot open: %s", self.spec, e)
            self.source = None
            self._set_down(True, f"cannot open {self.spec}: {e}".splitlines()[0], now)
            return
        if not self.bridge:
            person = Person(f"{self.index}:body", self.source, self.now_fn, self.far, single=True,
                            near=self.near)
            self.persons = {person.key: person}

    def _set_down(self, down: bool, reason: str, now: float) -> None:
        if down and not self.down:
            log.warning("device %s is down: %s", self.spec, reason)
            self.down_since = now
        elif not down and self.down:
            log.info("device %s is back", self.spec)
            self.down_since = None
        self.down, self.reason = down, reason if down else ""

    def update(self, now: float, assigned: set[str]) -> None:
        """Poll what no session polls (the bridge itself, people nobody performs with), pick up
        new people, forget old ones, and decide whether the device is down; ``assigned`` holds
        the keys of the people sessions poll."""
        src = self.source
        if src is None:
            if now - self.opened_at >= self.reconnect:
                self.reopens += 1
                self._open(now)
            return
        # What a session would poll with: a live device its own clock (monotonic, or a
        # simulation's), a recording the kiosk's time.
        clock = self.device_clock() if self.device_clock is not None else None
        if self.bridge:
            src.poll(clock)  # runs the bridge's frame timeouts; its own frames are the primary's
            self._bridge_people(now, assigned, clock)
        else:
            for key, p in self.persons.items():
                if key not in assigned:
                    p.poll(clock if p.t_engine_is_monotonic else now)
        for p in self.persons.values():
            if p.seen is not None and p.seen > self.last_frame:
                self.last_frame = p.seen
        problem = self.units().get("problem", "")
        if problem and problem != self._units_said:
            log.warning("device %s: %s", self.spec, problem)
        self._units_said = problem
        self._judge(now)

    def units(self) -> dict:
        """A Kinect bridge's units: {"units", "how", "problem"} ({} for other routes)."""
        return dict(getattr(self.source, "units_status", None) or {})

    def _bridge_people(self, now: float, assigned: set[str], clock) -> None:
        bridge = self.source
        for pid, ps in list(bridge.people.items()):
            key = f"{self.index}:{pid}"
            p = self.persons.get(key)
            if p is None or p.inner is not ps:  # new, or a recycled id: the bridge's new person
                p = self.persons[key] = Person(key, ps, self.now_fn, self.far, near=self.near)
                p.created = now
                self._farewells.discard(key)
            if key not in assigned:
                p.poll(clock)
            if not ps.link_state()[0] and key not in self._farewells:
                self._farewells.add(key)
                self.heard_at = now  # /lost_user: the bridge is alive, it says who left
        for key, p in list(self.persons.items()):
            last = p.seen if p.seen is not None else p.created
            if key not in assigned and now - last > FORGET_AFTER:
                bridge.forget(p.inner.person_id)
                del self.persons[key]
                self._farewells.discard(key)

    def _judge(self, now: float) -> None:
        src = self.source
        up, state, reason = src.link_state() if hasattr(src, "link_state") else (True, LIVE, "")
        if not self.bridge:
            st = src.status
            if (not up and state == LOST) or st.state == LOST:
                self._set_down(True, st.reason or reason or "the device is gone", now)
            elif st.state == CONNECTING and now - self.opened_at > self.nap_after:
                self._set_down(True, st.reason or "the device does not answer", now)
            elif st.state != CONNECTING:
                self._set_down(False, "", now)
        elif not up and state == LOST:
            self._set_down(True, reason or "the bridge's listener is gone", now)
        elif self.down and self.down_since is not None and max(self.last_frame, self.heard_at) > self.down_since:
            self._set_down(False, "", now)  # a frame, or a goodbye: the bridge talks again
        elif self.nap_after > 0 and np.isfinite(self.last_frame) and not self.down:
            # A bridge: silence tells nothing (nobody is there), unless a child stood mid-view
            # when every frame stopped at once and nobody said goodbye.
            quiet = now - self.last_frame
            last = [p for p in self.persons.values() if p.seen is not None and self.last_frame - p.seen < 0.2]
            stopped = last and all(p.middle and p.inner.link_state()[0] for p in last)
            if quiet > self.nap_after and stopped:
                self._set_down(True, f"the bridge went silent {quiet:.0f} s ago while a child stood mid-view", now)
        # A device that is gone is opened again; a bridge that fell silent is not (its listener
        # is fine: the bridge program is what stopped).
        gone = not self.bridge or not up
        if self.down and gone and not self._given and now - self.opened_at >= self.reconnect:
            self.reopens += 1
            try:
                src.close()
            except Exception as e:
                log.warning("device %s: close failed: %s", self.spec, e)
            self._open(now)

    def close(self) -> None:
        if self.source is not None:
            try:
                self.source.close()
            except Exception as e:
                log.warning("device %s: close failed: %s", self.spec, e)

    def state(self) -> dict:
        """What the status endpoint says about this device: ``state`` live, idle (a bridge with
        nobody in view: it sends nothing then, which is no fault), stalled, connecting, lost or
        down, and ``reason`` in words whenever it is not live."""
        st = getattr(self.source, "status", None)
        state = "down" if self.down or st is None else st.state
        reason = self.reason or (st.reason if st is not None else "") or ""
        people = sum(1 for p in self.persons.values() if p.present(self.now_fn()))
        if self.bridge and not self.down and not people:
            state = "idle"
            reason = ("nobody in view yet (the bridge sends nothing until someone is tracked)" if not st.frames
                      else "nobody in view (the bridge sends nothing then)")
        elif state != LIVE and not reason:
            reason = _STATE_WORDS.get(state, state)
        return {"route": self.spec, "state": state, "reason": reason, "people": people,
                "frames": int(st.frames) if st is not None else 0, "faults": self.faults, "reopens": self.reopens,
                **({"units": u["units"], "units_how": u["how"], "units_problem": u["problem"]}
                   if (u := self.units()) else {})}
