"""Recorded sources: a Clip (from a BVH file or anywhere) or a recording replayed as a Source.

Both follow the Source protocol of ``devices.source``: ``open()`` makes the source live,
``poll(now)`` returns every frame whose time on the source's own timeline is ``<= now - start``
that it has not returned yet, and after the last frame the status turns ``lost`` with the reason
``"end of stream"`` (unless ``loop=True``: the timeline then repeats with period
``duration + frame step`` and timestamps keep rising). A poll that lags two or more loops behind
skips whole missed loops (keeping the last one or two) and counts their frames in ``status.dropped``.

A recording knows its next frame: each poll that returned the frames due also returns the first
frame not yet due (``ahead`` is then 1, else 0), once, with ``lookahead=True`` (what the engine's
stream sources use: replay --loop, a session's ``source``), so the engine's live track holds the
frame after ``now`` and the tick path interpolates between frames exactly as the batch path does
(a sparse stream, 11 keys a second, is not held frame to frame).
"""
from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

from animesh.components.capture import Frame
from animesh.components.motion import Clip
from animesh.devices.recording import Recording, read_recording
from animesh.devices.timeline import on_play_timeline
from animesh.devices.source import CONNECTING, LIVE, LOST, SourceStatus, Topology
from animesh.engine.errors import UserError


def topology_from_clip(clip: Clip) -> Topology:
    """The Topology a clip's frames mean: kind "positions" when ``world_positions`` is set."""
    kw = {}
    for key in ("up", "forward"):
        if key in clip.meta:
            kw[key] = np.asarray(clip.meta[key], dtype=np.float64).reshape(3)
    return Topology(skeleton=clip.skeleton, units=float(clip.meta.get("units", 1.0)),
                    kind="positions" if clip.world_positions is not None else "rotations",
                    view=clip.meta.get("view"), **kw)


def _step(times: np.ndarray, hint: float | None) -> float:
    if hint is not None and hint > 0:
        return float(hint)
    if len(times) > 1:
        d = np.diff(times)
        d = d[d > 0]
        if len(d):
            return float(np.median(d))
    return 1.0 / 30.0


class _Replay:
    """Shared timeline logic: ``_times`` (F,) source-timeline seconds from 0, ``_make(i, shift, now)``."""

    name: str
    topology: Topology
    status: SourceStatus

    def __init__(self, name: str, times: np.ndarray, loop: bool, start: float, step: float | None,
                 lookahead: bool = False) -> None:
        self.name = name
        self.lookahead = bool(lookahead)
        self.ahead = 0             # frames ahead of ``now`` in the last poll's answer (0 or 1)
        self._ahead_until = -np.inf  # the local time the frame sent ahead is due at
        self.status = SourceStatus(state=CONNECTING, reason="not opened")
        self.loop = bool(loop)
        self.start = float(start)
        self._times = np.asarray(times, dtype=np.float64)
        n = len(self._times)
        self._period = (float(self._times[-1] - self._times[0]) if n else 0.0) + _step(self._times, step)
        self._next = 0
        self._loops = 0

    def open(self) -> None:
        self._next = 0
        self._loops = 0
        self.ahead = 0
        self._ahead_until = -np.inf
        if len(self._times) == 0:
            self.status.state, self.status.reason = LOST, "empty stream: no frames"
        else:
            self.status.state, self.status.reason = LIVE, ""

    def close(self) -> None:
        if self.status.state != LOST:
            self.status.state, self.status.reason = LOST, "closed"

    def poll(self, now: float | None = None) -> list[Frame]:
        """The frames due by ``now`` (engine seconds; None: ``time.monotonic()``, the clock a
        recording route starts on, as a live source's poll takes it)."""
        self.ahead = 0
        if self.status.state != LIVE:
            return []
        now = time.monotonic() if now is None else now
        local = float(now) - self.start
        n = len(self._times)
        out: list[Frame] = []
        if local < self._ahead_until:
            return out  # the frame sent ahead is not due yet: nothing new
        if self.loop:
            behind = local - (self._times[self._next] + self._loops * self._period)
            if behind >= 2 * self._period:
                skip = int(behind // self._period) - 1
                self._loops += skip
                self.status.dropped += skip * n
        while True:
            if self._next >= n:
                if not self.loop:
                    self.status.state, self.status.reason = LOST, "end of stream"
                    break
                self._next = 0
                self._loops += 1
            shift = self._loops * self._period
            if self._times[self._next] + shift > local:
                break
            out.append(self._make(self._next, shift, float(now)))
            self._next += 1
            if self._next >= n and not self.loop:
                self.status.state, self.status.reason = LOST, "end of stream"
                break
        if self.lookahead and self.status.state == LIVE and n:
            if self._next >= n:  # a looping stream: its next frame opens the next loop
                self._next = 0
                self._loops += 1
            shift = self._loops * self._period
            out.append(self._make(self._next, shift, float(now)))
            self._ahead_until = self._times[self._next] + shift
            self._next += 1
            self.ahead = 1
            if self._next >= n and self.loop:  # the next poll's frames open the next loop
                self._next = 0
                self._loops += 1
        self.status.frames += len(out)
        return out

    def _make(self, i: int, shift: float, now: float) -> Frame:  # pragma: no cover - abstract
        raise NotImplementedError


class ClipSource(_Replay):
    """A Clip as a Source. Frame ``f`` has ``t_device = clip.times[f]`` (plus the loop shift),
    ``rotations = local_rotations[f]``, ``translations = local_translations[f]`` and, for a
    positions clip, ``positions = world_positions[f]`` (all (J, ·) float64 copies).

    ``start`` is the engine time at which clip time 0 plays."""

    def __init__(self, clip: Clip, name: str | None = None, loop: bool = False, start: float = 0.0,
                 lookahead: bool = False) -> None:
        super().__init__(name or clip.name or "clip", clip.times - (clip.times[0] if len(clip.times) else 0.0),
                         loop, start, clip.meta.get("frame_time"), lookahead)
        self.clip = clip
        self.topology = topology_from_clip(clip)

    def _make(self, i: int, shift: float, now: float) -> Frame:
        c = self.clip
        return Frame(t_device=float(c.times[i]) + shift, t_engine=now,
                     rotations=c.local_rotations[i].copy(), translations=c.local_translations[i].copy(),
                     positions=None if c.world_positions is None else c.world_positions[i].copy())


class RecordingSource(_Replay):
    """One stream of a recording as a Source: the recorded frames come back unchanged except
    ``t_engine = now`` and ``t_device`` = their time on the recording's play timeline
    (:func:`devices.timeline.play_times`: the device time itself until the device clock first
    restarted, then moved on past each restart so every frame plays in order; ``restarts``
    lists the frames that start a new run), plus the loop shift; they play on the
    timeline ``t_device - t_device[0]`` from engine time ``start``."""

    def __init__(self, path_or_recording, stream: str | None = None, loop: bool = False,
                 start: float = 0.0, lookahead: bool = False) -> None:
        rec = path_or_recording if isinstance(path_or_recording, Recording) \
            else read_recording(os.fspath(path_or_recording))
        if not rec.streams:
            raise UserError(f"{rec.path or 'recording'}: holds no stream")
        if stream is None:
            stream = next(iter(rec.streams))
        if stream not in rec.streams:
            raise UserError(f"{rec.path or 'recording'}: no stream {stream!r} (streams: {', '.join(rec.streams)})")
        topology, frames = rec.streams[stream]
        frames, self.restarts = on_play_timeline(frames)
        t = np.array([f.t_device for f in frames], dtype=np.float64)
        super().__init__(stream, t - (t[0] if len(t) else 0.0), loop, start, None, lookahead)
        self.recording = rec
        self.topology = topology
        self._frames = frames
        self.warnings = list(rec.warnings)

    def _make(self, i: int, shift: float, now: float) -> Frame:
        f = self._frames[i]
        copy = lambda a: None if a is None else a.copy()  # noqa: E731
        return dataclasses.replace(f, t_device=f.t_device + shift, t_engine=now, t_arrival=float("nan"),
                                   positions=copy(f.positions),
                                   rotations=copy(f.rotations), translations=copy(f.translations),
                                   confidence=copy(f.confidence))
