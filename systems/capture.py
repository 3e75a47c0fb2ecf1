"""What the ingest system keeps of each source: the one mapping of its device clock onto engine
time, and its newest frame with that frame's world pose (docs/DESIGN.md §8, "Time").

A captured frame keeps its device time (``Frame.t_device``) untouched; a live frame also carries
its arrival (``Frame.t_arrival``, on the source's ``arrival_clock``), a recorded one NaN. Ingest
maps both onto engine time here, once, per source:

- engine time at arrival = ``clock.frame_end - (arrival_clock() - t_arrival)`` for live frames
  (the ticks of a frame reach ``frame_end``, the wall clock's "now"); the engine time the frame
  was polled at for recorded frames (they are polled on the engine's timeline);
- :class:`SourceClock` turns (device time, engine arrival) into the frame's engine time: the
  least-delayed sample sets the offset, which creeps up by ``drift`` per second so a slow
  device clock is followed; a recorded source keeps the offset of its first frame;
- it re-anchors when the engine's relation to the arrival clock changes (a stall, a pause, a
  frame whose ticks were dropped, catching up after one): every earlier mapped time moves by
  the same amount (``shift``), so the newest frame stays "just arrived"; and when the device
  clock jumps (back, or forward by more than the time that passed: a restart, a wrap, a
  recycled id): the new frame starts a new anchor after the old frames.

The World holds one :class:`Capture` per source entity in the ``capture`` resource (a dict).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from animesh.components.capture import CaptureRing, Frame

CAPTURE = "capture"


class SourceClock:
    """Device seconds → engine seconds for one source (see the module docstring).

    ``reset_after``: a device step back (or forward beyond the time that passed) larger than
    this is a clock jump, a smaller step back an out-of-order frame (refused); ``slack``: how far
    the engine's relation to the arrival clock may move before earlier frames move with it
    (a tick's quantisation and scheduling jitter stay below it)."""

    def __init__(self, drift: float = 1e-3, reset_after: float = 2.0, slack: float = 0.03) -> None:
        self.drift = float(drift)
        self.reset_after = float(reset_after)
        self.slack = float(slack)
        self.offset: float | None = None   # engine − device seconds
        self.last_device = -np.inf
        self.last_engine = -np.inf
        self.relation: float | None = None  # engine − arrival clock at the last anchor
        self.resets = 0     # device clock jumps
        self.anchors = 0    # re-anchors because the engine skipped or caught up time
        self.refused = 0    # out-of-order frames

    def anchor(self, t_device: float, t_engine: float) -> None:
        """Set the offset so ``t_device`` plays at ``t_engine`` (before the first frame)."""
        self.offset = float(t_engine) - float(t_device)

    def map(self, t_device: float, arrival: float, relation: float | None = None) -> tuple[float | None, float]:
        """One frame: ``t_device`` (device seconds), ``arrival`` the engine time it arrived at,
        ``relation`` engine − arrival clock now (None for a recorded source, whose offset stays
        that of its first frame). Returns (its engine time, or None when it is out of order;
        the seconds every earlier mapped time moved by)."""
        shift = 0.0
        if self.offset is not None and np.isfinite(self.last_device):
            step = t_device - self.last_device
            if step < -self.reset_after or step > self.reset_after + max(arrival - self.last_engine, 0.0):
                self.resets += 1
                self.offset = None
            elif step <= 0.0:
                self.refused += 1
                return None, 0.0
        if self.offset is not None and relation is not None:
            moved = relation - self.relation
            if abs(moved) > self.slack:
                shift = moved
                self.offset += moved
                self.last_engine += moved
                self.anchors += 1
                self.relation = relation
        sample = arrival - t_device
        if self.offset is None:
            self.offset = sample
            self.relation = relation
            # After a jump the new anchor comes after every earlier frame.
            t_engine = max(arrival, np.nextafter(self.last_engine, np.inf)) if np.isfinite(self.last_engine) else arrival
        else:
            if relation is not None:
                self.offset = min(self.offset + self.drift * (t_device - self.last_device), sample)
            t_engine = max(t_device + self.offset, self.last_engine)
            if relation is not None:
                t_engine = min(t_engine, max(arrival, self.last_engine))
        self.last_device = float(t_device)
        self.last_engine = float(t_engine)
        return float(t_engine), shift


@dataclass
class Capture:
    """One source as ingest leaves it each tick: ``clock`` its SourceClock, ``ring`` its newest
    frames (``ring.latest``, ``ring.total`` frames captured in all: a reader that saw a smaller
    total has a new frame to look at), ``world_pos`` (J, 3) float64 / ``world_rot`` (J, 4)
    float64 or None the newest frame's world pose in the source's axes, ``t_engine`` that
    frame's engine time, ``rejected`` frames refused (out of order, NaN where the device
    claims to see)."""

    clock: SourceClock = field(default_factory=SourceClock)
    ring: CaptureRing = field(default_factory=lambda: CaptureRing(capacity=1))  # the newest only: bounded memory
    world_pos: np.ndarray | None = None
    world_rot: np.ndarray | None = None
    t_engine: float = float("nan")
    rejected: int = 0

    def keep(self, frame: Frame, world_pos: np.ndarray, world_rot: np.ndarray | None, t_engine: float) -> None:
        """Make ``frame`` (its world pose, its engine time) the newest; the pose is copied into
        arrays kept from frame to frame (a steady tick allocates nothing that stays)."""
        self.ring.push(frame)
        self.world_pos = _into(self.world_pos, world_pos)
        self.world_rot = None if world_rot is None else _into(self.world_rot, world_rot)
        self.t_engine = float(t_engine)

    @property
    def latest(self) -> Frame | None:
        return self.ring.latest

    @property
    def total(self) -> int:
        return self.ring.total

    frames = total  # frames captured in all (what a reader compares to see a new one)


def _into(buf: np.ndarray | None, value: np.ndarray) -> np.ndarray:
    if buf is None or buf.shape != value.shape:
        return np.array(value, dtype=np.float64)
    buf[...] = value
    return buf


def capture_of(world, source_entity: int) -> Capture | None:
    """The Capture ingest keeps for ``source_entity`` (None before its first poll)."""
    return (world.resource(CAPTURE) or {}).get(source_entity)


def ensure_capture(world, source_entity: int) -> Capture:
    """The Capture of ``source_entity``, made now if ingest has not polled it yet (a reader
    that keeps it from setup on: the kiosk's chooser, the demo)."""
    captures = world.resource(CAPTURE)
    if captures is None:
        captures = {}
        world.insert_resource(CAPTURE, captures)
    cap = captures.get(source_entity)
    if cap is None:
        cap = captures[source_entity] = Capture()
    return cap
