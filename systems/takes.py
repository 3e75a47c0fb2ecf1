"""The timeline over all takes, and the recorder that turns live motion into a take (paper §3).

:class:`Timeline` (the ``timeline`` resource) holds the playhead. It advances one tick per tick
while playing; ``seek`` moves it; with ``loop`` on it wraps from the loop's out point (the end
of the last take unless set) to its in point (never while recording). The playhead is kept as
an anchor (``anchor_time`` at tick ``anchor_tick``) so its value at a tick is one
multiplication away from the tick count, not an accumulated sum.

Recording: between ``start_recording`` and ``stop_recording`` the ``record`` system appends, at
every tick, what each recorded live chain shows at that tick — the newest frame's cumulative
rotations (live sampling holds the newest frame) — at the playhead time relative to where the
take began. So a take replays exactly what the performer saw while recording it: sampling the
take at the playhead gives the live sample of that tick. Frames live in chunks while
recording (no buffer that doubles); the finished take is one MotionTrack per chain.

A symmetric copy of a live chain (systems.retarget.symmetry) is recorded as a chain of its own:
what it shows at the tick (the live track at its phase offset). With root motion on, each row
also keeps the travel the link's skeleton roots carry at the tick, so the take moves the
character as live did (``Take.root``), in playback, in a saved project and in an export.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from animesh.components import quat
from animesh.components.binding import ChainBinding
from animesh.components.motion import MotionTrack
from animesh.engine.errors import UserError

CHUNK = 1024  # ticks per recording chunk (8.5 s at 120 Hz)


@dataclass
class Recording:
    """A take in progress: the link it records, where it started (tick, playhead), and per
    recorded chain (``chains``: live chain k, or for a symmetric copy ``("copy", i)``, index i
    of ``link.copies``) a list of (CHUNK, K+1, 4) chunks and the times of the rows written so
    far; ``travel``: (CHUNK, 3) chunks of the root travel, when root motion is on."""

    link_source: int
    chains: list
    start_tick: int
    start_time: float
    chunks: list[list[np.ndarray]] = field(default_factory=list)
    times: list[list[np.ndarray]] = field(default_factory=list)
    rows: int = 0
    travel: list[np.ndarray] | None = None

    def append(self, k_index: int, t: float, q: np.ndarray) -> None:
        c, r = divmod(self.rows, CHUNK)
        if c == len(self.chunks[k_index]):
            self.chunks[k_index].append(np.empty((CHUNK,) + q.shape))
            self.times[k_index].append(np.empty(CHUNK))
        self.chunks[k_index][c][r] = q
        self.times[k_index][c][r] = t

    def append_travel(self, d: np.ndarray) -> None:
        c, r = divmod(self.rows, CHUNK)
        if c == len(self.travel):
            self.travel.append(np.empty((CHUNK, 3)))
        self.travel[c][r] = d

    def arrays(self, k_index: int) -> tuple[np.ndarray, np.ndarray]:
        """(times (F,), rotations (F, K+1, 4)) recorded so far for the k_index-th chain (F ≥ 1)."""
        t = np.concatenate(self.times[k_index])[: self.rows]
        q = np.concatenate(self.chunks[k_index])[: self.rows]
        return t, q


@dataclass
class Timeline:
    """The playhead over all takes, the engine time, and the take being recorded (or None).
    ``playhead_array`` and ``engine_array`` are the (1,) clocks the retarget system samples at."""

    dt: float
    playing: bool = True
    loop: bool = False
    end: float = 0.0
    anchor_time: float = 0.0
    anchor_tick: int = 0
    playhead: float = 0.0
    recording: Recording | None = None
    playhead_array: np.ndarray = field(default_factory=lambda: np.zeros(1))
    engine_array: np.ndarray = field(default_factory=lambda: np.zeros(1))

    def at_tick(self, tick: int) -> float:
        if not self.playing:
            return self.anchor_time
        return self.anchor_time + (tick - self.anchor_tick) * self.dt

    def seek(self, t: float, tick: int) -> None:
        if not np.isfinite(t) or t < 0:
            raise UserError(f"seek: the timeline time must be finite and ≥ 0, got {t}")
        if self.recording is not None:
            raise UserError("seek: stop recording first")
        self.anchor_time, self.anchor_tick = float(t), int(tick)
        self.playhead = self.anchor_time

    def play(self, tick: int) -> None:
        if not self.playing:
            self.anchor_tick = int(tick)
            self.playing = True

    def wraps(self, p: float, start: float, end: float) -> bool:
        """Whether playhead ``p`` is past the loop's out point ``end`` and goes back to ``start``."""
        return self.loop and self.recording is None and end > start and p > end + 1e-9

    def shown_at(self, tick: int, start: float, end: float) -> float:
        """The playhead tick ``tick`` will have, loop wrap included (what a timeline shows
        before that tick runs: never past the loop's out point)."""
        p = self.at_tick(tick)
        return start if self.wraps(p, start, end) else p

    def pause(self, tick: int) -> None:
        if self.recording is not None:
            raise UserError("pause: stop recording first")
        if self.playing:
            self.anchor_time = self.at_tick(tick)
            self.anchor_tick = int(tick)
            self.playing = False


def timeline(world) -> None:
    """System (fixed): the playhead and the engine time of this tick; loop wraps from the
    character's loop out point (default: the end of the last take, ``timeline.end``) to its in
    point (default 0), see ``Character.loop_points``."""
    tl: Timeline = world.resource("timeline")
    clock = world.resource("clock")
    chars = [ch for _, ch in world.each("character")]
    tl.end = max((ch.timeline_end() for ch in chars), default=0.0)
    start, end = chars[0].loop_points() if chars else (0.0, tl.end)
    p = tl.at_tick(clock.tick)
    if tl.wraps(p, start, end):
        tl.anchor_time, tl.anchor_tick = start, clock.tick
        p = start
    tl.playhead = p
    tl.playhead_array[0] = p
    tl.engine_array[0] = clock.time


def record(world) -> None:
    """System (fixed, after ingest and timeline): one row per recorded chain at this tick —
    the live track's rotations at this tick's engine time, as the retarget system samples
    them (between frames: interpolated; identity before the chain's first frame)."""
    tl: Timeline = world.resource("timeline")
    rec = tl.recording
    if rec is None:
        return
    link = world.get("link", rec.link_source)
    if link is None:
        return
    t = tl.playhead - rec.start_time
    now = float(tl.engine_array[0])
    for i, k in enumerate(rec.chains):
        offset = 0.0
        if isinstance(k, tuple):  # a symmetric copy: its chain's track at its phase offset
            k, offset = link.copies[k[1]][0], float(link.copies[k[1]][3])
        q = link.library.sample(k, now + offset)
        if q is None:
            q = quat.identity(int(link.library.nk[k]))
        rec.append(i, t, q)
    if rec.travel is not None:
        rec.append_travel(link.root_motion.travel if link.root_motion is not None else np.zeros(3))
    rec.rows += 1


def start_recording(world, source_entity: int, tick: int) -> Recording:
    """Begin a take of every bound chain of the source's link, at this tick's playhead."""
    tl: Timeline = world.resource("timeline")
    if tl.recording is not None:
        raise UserError("record_start: already recording")
    link = world.get("link", source_entity)
    if link is None or not len(link.rows):
        raise UserError("record_start: nothing is bound live (select a match or bind chains first)")
    chains = [k for k, t in enumerate(link.targets) if t]
    chains += [("copy", i) for i, c in enumerate(link.copies) if link.targets[c[0]]]
    rec = Recording(source_entity, chains, int(tick), tl.at_tick(tick),
                    chunks=[[] for _ in chains], times=[[] for _ in chains],
                    travel=[] if link.root_motion is not None else None)
    if not tl.playing:
        tl.play(tick)
    tl.recording = rec
    return rec


@dataclass
class TakeData:
    """A finished (or, for an autosave, partial) take: per chain its MotionTrack and the
    ChainBinding of its target (track index left to the op that adds it), and its timeline
    span; ``root`` (F, 4) rows of take time and root travel, or None (root motion off)."""

    tracks: list[MotionTrack]
    chains: list[ChainBinding]
    start: float
    duration: float
    root: np.ndarray | None = None


def take_data(world, rec: Recording) -> TakeData | None:
    """The take a recording made so far (None when no tick was recorded)."""
    link = world.get("link", rec.link_source)
    if link is None or rec.rows == 0:
        return None
    tracks, chains = [], []
    by_chain = {c.chain_id: c for c in link.bound}
    for i, k in enumerate(rec.chains):
        copy = ""
        if isinstance(k, tuple):
            chain = link.copy_bound[k[1]] if k[1] < len(link.copy_bound) else None
            k = link.copies[k[1]][0]
            copy = f" on {chain.target_joints[0]}..{chain.target_joints[-1]}" if chain is not None else ""
        else:
            chain = by_chain.get(k)
        if chain is None or k not in by_chain:
            continue
        times, rots = rec.arrays(i)
        lib = link.library
        params = lib.params_buf[lib.param_start[k]:lib.param_start[k] + lib.nk[k]].copy()
        live = link.chains[k]
        basis = live.basis if live.rest_pos is not None else np.eye(3)
        tracks.append(MotionTrack(times=times, params=params, basis=basis, rotations=rots,
                                  source_joints=list(live.names), name=f"take:{live.names[0]}..{live.names[-1]}{copy}"))
        chains.append(chain)
    if not tracks:
        return None
    duration = float(max(t.times[-1] for t in tracks))
    root = None
    if rec.travel is not None:
        root = np.concatenate([tracks[0].times[:, None], np.concatenate(rec.travel)[: rec.rows]], axis=1)
    return TakeData(tracks, chains, rec.start_time, duration, root)


def stop_recording(world) -> TakeData | None:
    """End the take in progress; returns what it recorded (None when nothing was)."""
    tl: Timeline = world.resource("timeline")
    rec = tl.recording
    if rec is None:
        raise UserError("record_stop: not recording")
    tl.recording = None
    return take_data(world, rec)
