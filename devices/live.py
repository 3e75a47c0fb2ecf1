"""The common body of the live routes: a queued, self-reporting Source.

- :class:`LiveSource` is what every live route builds on: the reader thread calls
  :meth:`LiveSource.emit`, the engine calls :meth:`LiveSource.poll`; status, faults, the bounded
  queue and the stall/lost logic live here, so every route behaves the same when it breaks.
  A frame keeps its device time and gains its arrival (``Frame.t_arrival``, on
  ``arrival_clock``); the engine maps both onto engine time in one place, the ingest system
  (systems.capture).

- :class:`EngineFeed` wraps a live source for the engine loop: polls it on its arrival clock
  (so its stall/lost logic works whatever the engine's time) and conditions its frames
  (dropout policy, One Euro filter). It changes no time.

Nothing raises out of ``poll``. The filters themselves are in :mod:`devices.filters`.
"""
from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np

from animesh.components.capture import Frame
from animesh.devices import oscwire
from animesh.devices.filters import HOLD, DropoutPolicy, OneEuroFilter
from animesh.devices.source import (
    CONNECTING,
    LIVE,
    LOST,
    STALLED,
    BoundedQueue,
    SourceStatus,
    Topology,
    implausible,
)


class DeviceOrder:
    """Whether a device's timestamps come in order: a step back of less than ``reset_after``
    seconds is out of order; a larger one is a device restart and is let through (the engine
    maps times, systems.capture). ``reset()`` after a reconnect: anything goes next."""

    def __init__(self, reset_after: float = 2.0) -> None:
        self.reset_after = float(reset_after)
        self.reset()

    def reset(self) -> None:
        self._last = -np.inf

    def accept(self, t_device: float) -> bool:
        step = float(t_device) - self._last
        if -self.reset_after <= step <= 0.0:
            return False
        self._last = float(t_device)
        return True


class LiveSource:
    """Common body of the live sources (implements ``devices.source.Source``).

    Subclasses start their reader in ``_start()`` and stop it in ``_stop()``; the reader calls
    :meth:`emit` per decoded frame, :meth:`fault` per bad input and :meth:`link` when the
    connection changes. ``poll`` drains the queue and works out the state:

    - the link is down → its state (connecting / lost) and reason;
    - no frame yet → connecting;
    - no frame for ``stall_after`` seconds → stalled; for ``lost_after`` (if not None) → lost;
    - otherwise live.

    ``t_engine_is_monotonic`` (True): ``poll(now)`` takes ``now`` on the arrival clock
    (``time.monotonic``), so the engine consumes it through :class:`EngineFeed`.

    ``clock`` (:class:`DeviceOrder`) refuses out-of-order timestamps (a fault); a device
    restart goes through (ingest re-anchors)."""

    stall_after = 0.5
    lost_after: float | None = None
    t_engine_is_monotonic = True
    arrival_clock = staticmethod(time.monotonic)

    def __init__(self, name: str, topology: Topology, capacity: int = 1024) -> None:
        self.name = name
        self.topology = topology
        self.status = SourceStatus(CONNECTING, "not opened")
        self._queue = BoundedQueue(capacity)
        self.clock = DeviceOrder()
        self._lock = threading.Lock()
        self._link_up = False
        self._link_state, self._link_reason = CONNECTING, "not opened"
        self._last_arrival: float | None = None
        self._faults = 0
        self._last_fault = ""
        self._extra_dropped = 0
        self._opened = False

    # -- reader side (any thread) ---------------------------------------------------------
    def emit(self, t_device: float, arrival: float, positions=None, rotations=None,
             translations=None, confidence=None) -> bool:
        """Queue one frame; False (and a fault) when it holds non-finite or implausible values
        (``devices.source.implausible``) or is out of order. NaN positions of joints with
        confidence 0 are absent joints, not a fault. Nothing of a refused frame is kept, so the
        next good frame goes through."""
        for what, arr in (("position", positions), ("rotation", rotations),
                          ("translation", translations), ("confidence", confidence)):
            seen = None if confidence is None else np.asarray(confidence) > 0
            if what == "position" and arr is not None and seen is not None and seen.shape == np.shape(arr)[:1]:
                arr = np.asarray(arr)[seen]
            if arr is not None and not np.all(np.isfinite(arr)):
                self.fault(f"non-finite {what} value")
                return False
        why = implausible(t_device, positions, translations, self.topology.units)
        if why is not None:
            self.fault(why)
            return False
        with self._lock:
            in_order = self.clock.accept(t_device)
        if not in_order:
            self.fault(f"out-of-order device timestamp {t_device:.6f} s")
            return False
        self._queue.put(Frame(t_device=float(t_device), t_engine=float(arrival), t_arrival=float(arrival),
                              positions=positions, rotations=rotations, translations=translations,
                              confidence=confidence))
        self._last_arrival = arrival
        return True

    def fault(self, why: str) -> None:
        with self._lock:
            self._faults += 1
            self._last_fault = why

    def drop(self, n: int = 1) -> None:
        """Count frames lost before they reached the queue (a sequence gap, a full socket)."""
        with self._lock:
            self._extra_dropped += n

    def link(self, up: bool, state: str = CONNECTING, reason: str = "") -> None:
        self._link_up = up
        if not up:
            self._link_state, self._link_reason = state, reason

    def link_state(self) -> tuple[bool, str, str]:
        """(link up, state when down, reason): what the reader last said about the connection,
        without draining the queue (``poll`` would)."""
        return self._link_up, self._link_state, self._link_reason

    # -- engine side ----------------------------------------------------------------------
    def open(self) -> None:
        if self._opened:
            return
        self._opened = True
        self.link(False, CONNECTING, "opening")
        self._start()

    def close(self) -> None:
        if not self._opened:
            return
        self._opened = False
        self._stop()
        self.link(False, LOST, "closed")
        self.status.state, self.status.reason = LOST, "closed"

    def _start(self) -> None:  # pragma: no cover - subclasses
        raise NotImplementedError

    def _stop(self) -> None:  # pragma: no cover - subclasses
        raise NotImplementedError

    def _on_poll(self, now: float) -> None:
        """Hook for timeouts a subclass handles on the engine thread."""

    def poll(self, now: float | None = None) -> list[Frame]:
        now = time.monotonic() if now is None else now
        try:
            self._on_poll(now)
        except Exception as err:  # a bug in a decoder must not stop the show
            self.fault(f"poll: {err}")
        frames = self._queue.drain()
        st = self.status
        st.frames += len(frames)
        with self._lock:
            st.faults = self._faults
            st.last_fault = self._last_fault
            st.dropped = self._queue.dropped + self._extra_dropped
        last = self._last_arrival
        if not self._opened:
            st.state, st.reason = LOST, "closed"
        elif not self._link_up:
            st.state, st.reason = self._link_state, self._link_reason
        elif last is None:
            st.state, st.reason = CONNECTING, "waiting for the first frame"
        else:
            quiet = now - last
            if self.lost_after is not None and quiet > self.lost_after:
                st.state, st.reason = LOST, f"no data for {quiet:.1f} s"
            elif quiet > self.stall_after:
                st.state, st.reason = STALLED, f"no data for {quiet:.1f} s"
            else:
                st.state, st.reason = LIVE, ""
        return frames


class EngineFeed:
    """A live source as an engine loop consumes it (implements ``devices.source.Source``).

    The engine polls with its own time; this wrapper polls the source on its arrival clock
    (``clock``, default ``time.monotonic``; a simulation that feeds the source on its own
    timeline passes that timeline's clock), so its stall/lost logic and frame timeouts work,
    and says which clock that is (``arrival_clock``, what ingest maps arrivals from). Frames
    keep their device and arrival times.

    Conditioning, in this order: ``dropout`` (:class:`DropoutPolicy`: "hold" or "relax"; a
    joint below ``threshold`` confidence, or NaN, holds its last good value or relaxes to the
    topology's rest) and ``smooth`` (:class:`OneEuroFilter` with its documented defaults,
    scaled by the topology's units), both on the arrival times. Recordings should read the raw
    source, not this."""

    def __init__(self, source, smooth: bool = True, dropout: str = HOLD, relax_seconds: float = 1.0,
                 threshold: float = 0.3, clock=None) -> None:
        self.source = source
        self._clock = time.monotonic if clock is None else clock
        self.smooth = bool(smooth)
        self._dropout_args = (dropout, relax_seconds, threshold)
        self._joints = -1
        self._last = -np.inf

    @property
    def name(self) -> str:
        return self.source.name

    @property
    def topology(self) -> Topology:
        return self.source.topology

    @property
    def status(self) -> SourceStatus:
        return self.source.status

    def arrival_clock(self) -> float:
        """Now on the clock the frames' ``t_arrival`` is on."""
        return self._clock()

    def open(self) -> None:
        self.source.open()

    def close(self) -> None:
        self.source.close()

    def _conditioners(self):
        sk = self.topology.skeleton
        if sk.joint_count != self._joints:  # first poll, or a rig that sent a new HELLO
            self._joints = sk.joint_count
            mode, relax, threshold = self._dropout_args
            self._policy = DropoutPolicy(sk.joint_count, mode, relax, threshold) if sk.joint_count else None
            self._filter = OneEuroFilter(units=self.topology.units) if self.smooth else None
            self._rest = sk.rest_world()[0] / max(float(self.topology.units), 1e-12)
        return self._policy, self._filter

    def poll(self, now: float | None = None) -> list[Frame]:
        """now : the engine's time (unused: the source is polled on the arrival clock) →
        the conditioned frames, times untouched."""
        frames = self.source.poll(self._clock())
        if not frames:
            return frames
        policy, smoother = self._conditioners()
        out = []
        for fr in frames:
            # The filters need rising times: the arrival (several frames read at once share
            # one), a microsecond after the previous frame's at least.
            t = fr.t_arrival if np.isfinite(fr.t_arrival) else fr.t_device
            t = max(t, self._last + 1e-6)
            self._last = t
            pos, rot, conf = fr.positions, fr.rotations, fr.confidence
            try:
                if policy is not None and pos is not None and len(pos) == self._joints:
                    pos, conf = policy.apply_positions(pos, conf, t, self._rest)
                    if smoother is not None:
                        pos = smoother(pos, t)
                elif policy is not None and rot is not None and len(rot) == self._joints:
                    rot, conf = policy.apply_rotations(rot, conf, t)
                    if smoother is not None:
                        rot = smoother.rotations(rot, t)
            except (ValueError, IndexError) as err:  # a frame that does not fit: skip, never stop
                fault = getattr(self.source, "fault", None)
                if fault is not None:
                    fault(f"conditioning: {err}")
                continue
            out.append(dataclasses.replace(fr, positions=pos, rotations=rot, confidence=conf))
        return out


def wait_for_topology(source, timeout: float = 3.0, step: float = 0.02) -> bool:
    """Wait (without polling frames away) until ``source.topology`` has joints; a serial rig
    declares its joints in HELLO. True when it has them."""
    end = time.monotonic() + timeout
    while source.topology.skeleton.joint_count == 0 and time.monotonic() < end:
        time.sleep(step)
    return source.topology.skeleton.joint_count > 0


class OscUdpSource(LiveSource):
    """A LiveSource fed by OSC datagrams on UDP (the Kinect bridges, VMC). Subclasses set
    ``listen``, ``port`` and ``_rx_lock`` (held while a datagram's messages are applied; the
    LiveSource's own ``_lock`` guards its queue) and implement ``_message(message, arrival)``; they may
    override ``_after_datagram(messages, data, arrival)`` (called under the lock)."""

    _rx = None

    def _start(self) -> None:
        try:
            self._rx = oscwire.UdpReceiver(self.handle_datagram, self.listen, self.port, self.name)
        except OSError as err:
            self.link(False, LOST, f"cannot listen on {self.listen}:{self.port}: {err.strerror or err}")
            return
        self.port = self._rx.port
        self._rx.start()
        self.link(True)

    def _stop(self) -> None:
        if self._rx is not None:
            self._rx.stop()
            self._rx = None

    def handle_datagram(self, data: bytes, arrival: float) -> None:
        """Decode one datagram (called by the listener thread; public for tests and benchmarks):
        a bad datagram or message is a counted fault, never an exception."""
        try:
            messages = oscwire.decode(data)
        except oscwire.OscError as err:
            self.fault(f"bad datagram: {err}")
            return
        with self._rx_lock:
            for m in messages:
                try:
                    self._message(m, arrival)
                except (TypeError, ValueError, IndexError, OverflowError) as err:  # int(inf): OverflowError
                    self.fault(f"{m.address}: {err}")
            self._after_datagram(messages, data, arrival)

    def _after_datagram(self, messages, data: bytes, arrival: float) -> None:
        pass

    def _message(self, m, arrival: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError
