"""Naming and the timeline's edits of takes, registered in :data:`systems.editing.log.OPS`:

- ``rename {from, to}``: rename a joint (a part is named by its root joint, so renaming the root
  renames the part). Everything that names it follows: the skeleton, every chain's target
  joints, the takes' parts and the suggested bindings (``default_binds``); nothing moves.
- ``rename_take {take, to}``: rename a take.
- ``split_take {take, at}``: split a take at timeline time ``at`` into two takes, the first
  keeping the name, the second named ``{name} (2)`` (``(3)`` … when taken).
- ``trim_take {take, start?, end?}``: keep only the frames of a take between the timeline times
  ``start`` and ``end`` (either may be left out: that end stays); a half of a split still
  drives nothing outside its span after it is trimmed.
- ``set_loop {in?, out?}``: the loop's in and out points (timeline seconds; both left out: the
  loop runs over every take again). Stored in the project (``meta["loop"]``).

A take's frames are cut where they are, never resampled: a split or a trim falls on the take's
last frame at or before the time given. A take holds its first pose before it starts and its
last after it ends; the halves of a split must not, or the first would hold its end pose on top
of the second (takes on one part compose). So the first half ends with a frame of identity
rotations SEAM seconds after the cut frame, and the second starts with one at the cut frame's
time, its copy of the cut frame SEAM later: each drives nothing outside its own span, and the
character's motion is the original's at every frame of the take and before and after it (and
within SEAM of it in the one frame interval after the cut).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from animesh.components.character import LOOP
from animesh.components.motion import MotionTrack
from animesh.systems.editing.base import EditError, Op, chain_copy, check_number, clone, next_chain_id
from animesh.systems.retarget.chains import rebuild_rows
from animesh.systems.retarget.root_motion import slice_travel

SEAM = 1e-5            # seconds between a split half's last frame and its frame of no motion
FRAME_TOLERANCE = 1e-6  # a time this close to a frame is that frame (the playhead at a tick, rounded)


def check_name(x, what: str) -> str:
    """A name a joint or take may take: a non-empty string without , = # or a line break (the
    characters bindings and session arguments split on), not only spaces."""
    if not isinstance(x, str) or not x.strip() or any(c in x for c in ",=#\n\r") or x != x.strip():
        raise EditError(f"{what} must be a non-empty name without , = # or spaces at its ends, got {x!r}")
    return x


def take_index(ch, name) -> int:
    i = next((i for i, t in enumerate(ch.takes) if t.name == name), None)
    if i is None:
        raise EditError(f"no take named {name!r} (takes: {', '.join(t.name for t in ch.takes) or 'none'})")
    return i


class Rename(Op):
    """Rename joint ``from`` to ``to`` (see the module docstring)."""
    name, keys = "rename", ("src", "dst")

    def _apply(self, ch):
        old = self.src
        if not isinstance(old, str) or old not in ch.skeleton.names:
            raise EditError(f"no joint named {old!r}")
        new = check_name(self.dst, "the new name")
        if new == old:
            raise EditError(f"{old!r} is already called that")
        if new in ch.skeleton.names:
            raise EditError(f"joint name {new!r} is taken: choose another")

        def swap(names):
            return [new if n == old else n for n in names]

        sk = dataclasses.replace(ch.skeleton, names=swap(ch.skeleton.names))
        chains = [chain_copy(c, target_joints=swap(c.target_joints)) if old in c.target_joints else c
                  for c in ch.chains]
        takes = [dataclasses.replace(t, part=new) if t.part == old else t for t in ch.takes]
        binds = [(list(s), swap(t)) for s, t in ch.default_binds]
        # the joint indices do not change: the binding rows, skin and arrays are shared as they are
        return clone(ch, skeleton=sk, chains=chains, takes=takes, default_binds=binds)


class RenameTake(Op):
    """Rename the take named ``take`` to ``to``."""
    name, keys = "rename_take", ("take", "dst")

    def _apply(self, ch):
        i = take_index(ch, self.take)
        new = check_name(self.dst, "the new name")
        if new == self.take:
            raise EditError(f"{new!r} is already called that")
        if any(t.name == new for t in ch.takes):
            raise EditError(f"take name {new!r} is taken: choose another")
        takes = list(ch.takes)
        takes[i] = dataclasses.replace(takes[i], name=new)
        return clone(ch, takes=takes)


def _frame_at(times: np.ndarray, t: float) -> int:
    """The last frame at or before take time ``t`` (a frame within FRAME_TOLERANCE counts)."""
    return int(np.searchsorted(times, t + FRAME_TOLERANCE, side="right")) - 1


def _still(track: MotionTrack, time: float) -> tuple[np.ndarray, np.ndarray]:
    """A frame of no motion (identity cumulative rotations) of ``track`` at ``time``."""
    q = np.zeros((1,) + track.rotations.shape[1:])
    q[..., 3] = 1.0
    return np.array([time]), q


def _still_at(track: MotionTrack, f: int) -> bool:
    """Frame ``f`` of ``track`` is one of no motion (every rotation the identity)."""
    q = track.rotations[f]
    return bool(np.all(q[..., :3] == 0.0) and np.all(q[..., 3] == 1.0))


def _piece(track: MotionTrack, a: int, b: int, lead: bool, tail: bool) -> MotionTrack:
    """Frames a..b (inclusive) of ``track`` with times from 0; ``lead``: a frame of no motion
    at 0 and the first frame moved to SEAM; ``tail``: a frame of no motion SEAM after the last."""
    times = track.times[a:b + 1] - track.times[a]
    rots = track.rotations[a:b + 1]
    if lead:
        t0, q0 = _still(track, 0.0)
        first = np.array([min(SEAM, 0.5 * times[1]) if len(times) > 1 else SEAM])
        times = np.concatenate([t0, first, times[1:]])
        rots = np.concatenate([q0, rots])
    if tail:
        t1, q1 = _still(track, float(times[-1]) + SEAM)
        times = np.concatenate([times, t1])
        rots = np.concatenate([rots, q1])
    return MotionTrack(times, track.params, track.basis, rots, list(track.source_joints), track.name)


class SplitTake(Op):
    """Split the take named ``take`` at timeline time ``at`` into two (module docstring)."""
    name, keys = "split_take", ("take", "at")

    def _apply(self, ch):
        i = take_index(ch, self.take)
        t = ch.takes[i]
        at = check_number(self.at, "at", lo=0.0, open_=False)
        start = ch.take_start(t)
        local = at - start
        cuts = {}
        for k in t.tracks:
            times = ch.tracks[k].times - ch.tracks[k].times[0]
            f = _frame_at(times, local)
            if f < 1 or f >= len(times) - 1:
                raise EditError(f"split_take: {at:g} s is not inside {t.name!r} "
                                f"({start:g} .. {start + t.duration:g} s): split between its first and last frames")
            cuts[k] = f
        k0 = t.tracks[0]
        cut_time = float(ch.tracks[k0].times[cuts[k0]] - ch.tracks[k0].times[0])
        tracks = list(ch.tracks)
        second = {}
        for k, f in cuts.items():
            tr = ch.tracks[k]
            tracks[k] = _piece(tr, 0, f, lead=False, tail=True)
            second[k] = len(tracks)
            tracks.append(_piece(tr, f, len(tr.times) - 1, lead=True, tail=False))
        chains, nid = list(ch.chains), next_chain_id(ch.chains)
        for c in ch.chains:  # every chain that plays the take (copies and pastes of it too)
            if c.track in cuts:
                # the second half's time 0 is the cut frame's time (its frame of no motion)
                shift = float(ch.tracks[c.track].times[cuts[c.track]] - ch.tracks[c.track].times[0])
                chains.append(chain_copy(c, chain_id=nid, track=second[c.track], time_offset=c.time_offset - shift))
                nid += 1
        names = {x.name for x in ch.takes}
        n = 2
        while f"{t.name} ({n})" in names:
            n += 1
        takes = list(ch.takes)
        at_cut = float(ch.tracks[k0].times[cuts[k0]])  # each half keeps the root travel of its frames
        end = max(float(t.root[-1, 0]), at_cut) if t.root is not None else 0.0
        takes[i] = dataclasses.replace(t, duration=cut_time, root=slice_travel(t.root, 0.0, at_cut))
        takes.append(dataclasses.replace(t, name=f"{t.name} ({n})", tracks=[second[k] for k in t.tracks],
                                         start=float(t.start) + cut_time, duration=float(t.duration) - cut_time,
                                         root=slice_travel(t.root, at_cut, end)))
        new = clone(ch, tracks=tracks, chains=chains, takes=takes)
        rebuild_rows(new)
        return new


class TrimTake(Op):
    """Keep the frames of the take named ``take`` between timeline times ``start`` and ``end``."""
    name, keys = "trim_take", ("take", "start", "end")
    optional = ("start", "end")

    def _apply(self, ch):
        i = take_index(ch, self.take)
        t = ch.takes[i]
        if self.start is None and self.end is None:
            raise EditError("trim_take needs start or end (timeline seconds)")
        begin = ch.take_start(t)
        a = begin if self.start is None else check_number(self.start, "start", lo=0.0, open_=False)
        b = begin + t.duration if self.end is None else check_number(self.end, "end", lo=0.0, open_=False)
        tracks, span = list(ch.tracks), {}
        for k in t.tracks:
            rel = ch.tracks[k].times - ch.tracks[k].times[0]
            fa = int(np.searchsorted(rel, a - begin - FRAME_TOLERANCE, side="left"))
            fb = _frame_at(rel, b - begin)
            if fb - fa < 1:
                raise EditError(f"trim_take: {a:g} .. {b:g} s keeps less than two frames of {t.name!r} "
                                f"({begin:g} .. {begin + t.duration:g} s)")
            span[k] = (fa, fb)
            # a split half drives nothing past its cut end: trimmed, it still does not
            tr, last = ch.tracks[k], len(rel) - 1
            tracks[k] = _piece(tr, fa, fb, lead=fa > 0 and _still_at(tr, 0), tail=fb < last and _still_at(tr, last))
        k0 = t.tracks[0]
        t0 = ch.tracks[k0].times
        cut = float(t0[span[k0][0]] - t0[0])
        chains = []
        for c in ch.chains:
            if c.track in span:
                tt = ch.tracks[c.track].times
                c = chain_copy(c, time_offset=c.time_offset - float(tt[span[c.track][0]] - tt[0]))
            chains.append(c)
        takes = list(ch.takes)
        takes[i] = dataclasses.replace(t, start=float(t.start) + cut,
                                       duration=float(t0[span[k0][1]] - t0[span[k0][0]]),
                                       root=slice_travel(t.root, float(t0[span[k0][0]]), float(t0[span[k0][1]])))
        new = clone(ch, tracks=tracks, chains=chains, takes=takes)
        rebuild_rows(new)
        return new


class SetLoop(Op):
    """The loop's in and out points (module docstring)."""
    name, keys = "set_loop", ("in_", "out")
    optional = ("in_", "out")

    def _apply(self, ch):
        meta = {k: v for k, v in ch.meta.items() if k != LOOP}
        if self.in_ is not None or self.out is not None:
            a = 0.0 if self.in_ is None else check_number(self.in_, "in", lo=0.0, open_=False)
            b = None if self.out is None else check_number(self.out, "out", lo=0.0, open_=False)
            if b is not None and b <= a:
                raise EditError(f"set_loop: out ({b:g} s) must come after in ({a:g} s)")
            meta[LOOP] = {"in": a, "out": b}
        return clone(ch, meta=meta)
