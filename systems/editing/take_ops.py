"""Operations that add a recorded take to a character, mute or unmute one (paper §3, layered
passes). A take is data, not a reference to a device: its tracks and the bindings of its
target chains travel inside the op, so the edit log replays it anywhere, and undo removes it
like any edit.

JSON form: ``{"op": "add_take", "name", "part", "start", "duration", "layer"?, "tracks":
[{"times", "params", "basis", "rotations", "source_joints", "name"}], "chains":
[{"target_joints", "params", "basis", "frames"}], "root"?}`` (``root``: (F, 4) rows of take time
and root travel x, y, z, when the take recorded root motion); array fields are nested lists in a JSON
file and numpy arrays in memory (the project file stores them as .npy members).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from animesh.components.binding import ChainBinding
from animesh.components.motion import MotionTrack, Take
from animesh.systems.editing.base import EditError, Op, check_number, clone
from animesh.systems.retarget.chains import rebuild_rows


def _array(x, what, shape_tail=None) -> np.ndarray:
    try:
        a = np.asarray(x, np.float64)
    except (TypeError, ValueError):
        raise EditError(f"{what} must be an array of numbers") from None
    if not np.all(np.isfinite(a)):
        raise EditError(f"{what} holds NaN or infinity")
    if shape_tail is not None and a.shape[a.ndim - len(shape_tail):] != tuple(shape_tail):
        raise EditError(f"{what} has shape {a.shape}, expected (…, {', '.join(map(str, shape_tail))})")
    return a


def _track(d, i) -> MotionTrack:
    if isinstance(d, MotionTrack):
        return d
    if not isinstance(d, dict):
        raise EditError(f"tracks[{i}] must be an object")
    try:
        return MotionTrack(times=_array(d["times"], f"tracks[{i}].times"),
                           params=_array(d["params"], f"tracks[{i}].params"),
                           basis=_array(d["basis"], f"tracks[{i}].basis", (3, 3)),
                           rotations=_array(d["rotations"], f"tracks[{i}].rotations", (4,)),
                           source_joints=[str(n) for n in d.get("source_joints", [])], name=str(d.get("name", "")))
    except KeyError as e:
        raise EditError(f"tracks[{i}]: missing field {e.args[0]!r}") from None
    except ValueError as e:
        raise EditError(f"tracks[{i}]: {e}") from None


def _chain(d, i) -> ChainBinding:
    if isinstance(d, ChainBinding):
        return d
    if not isinstance(d, dict) or not isinstance(d.get("target_joints"), list):
        raise EditError(f"chains[{i}] must be an object with target_joints")
    try:
        return ChainBinding(chain_id=0, track=0, target_joints=[str(n) for n in d["target_joints"]],
                            params=_array(d["params"], f"chains[{i}].params"),
                            basis=_array(d["basis"], f"chains[{i}].basis", (3, 3)),
                            frames=_array(d["frames"], f"chains[{i}].frames", (4,)),
                            source_joints=d.get("source_joints"))
    except KeyError as e:
        raise EditError(f"chains[{i}]: missing field {e.args[0]!r}") from None


def _track_json(t: MotionTrack) -> dict:
    return {"times": t.times, "params": t.params, "basis": t.basis, "rotations": t.rotations,
            "source_joints": list(t.source_joints), "name": t.name}


def _chain_json(c: ChainBinding) -> dict:
    return {"target_joints": list(c.target_joints), "params": c.params, "basis": c.basis, "frames": c.frames,
            "source_joints": None if c.source_joints is None else list(c.source_joints)}


class AddTake(Op):
    """Add a take: its tracks to the library and one binding per target chain sampling them
    (time offset ``-start``, so timeline time ``start`` plays the take's time 0), on a layer
    above every existing one, and its Take record. Refused when a target chain is not a chain
    of the character."""
    name, keys = "add_take", ("name_", "part", "start", "duration", "layer", "tracks", "chains", "root")
    optional = ("part", "root")

    def _apply(self, ch):
        name = self.name_ if isinstance(self.name_, str) and self.name_ else f"take {len(ch.takes) + 1}"
        start = check_number(self.start, "start", lo=0.0, open_=False)
        duration = check_number(self.duration, "duration", lo=0.0, open_=False)
        if not isinstance(self.tracks, list) or not isinstance(self.chains, list) or not self.tracks \
                or len(self.tracks) != len(self.chains):
            raise EditError("add_take needs as many tracks as chains (at least one)")
        tracks = [_track(t, i) for i, t in enumerate(self.tracks)]
        chains = [_chain(c, i) for i, c in enumerate(self.chains)]
        sk = ch.skeleton
        for c in chains:
            try:
                sk.chain(c.target_joints)
            except (KeyError, ValueError) as e:
                raise EditError(f"chain {c.target_joints[0]}..{c.target_joints[-1]}: {e.args[0] if e.args else e}") from None
            if len(c.params) != len(c.target_joints) or len(c.frames) != len(c.target_joints) - 1:
                raise EditError(f"chain {c.target_joints[0]}..{c.target_joints[-1]}: params or frames do not fit it")
        root = None
        if self.root is not None:
            root = _array(self.root, "root", (4,))
            if root.ndim != 2 or not len(root) or np.any(np.diff(root[:, 0]) < 0):
                raise EditError("root must be rows of (time, x, y, z) with times that do not fall")
        layer = int(self.layer) if self.layer is not None else max([c.layer for c in ch.chains], default=-1) + 1
        first = len(ch.tracks)
        nid = max([c.chain_id for c in ch.chains], default=-1) + 1
        new_chains = [dataclasses.replace(c, chain_id=nid + i, track=first + i, time_offset=-start, layer=layer)
                      for i, c in enumerate(chains)]
        take = Take(name, list(range(first, first + len(tracks))), str(self.part or chains[0].target_joints[0]),
                    start, duration, layer, root=root)
        new = clone(ch, tracks=list(ch.tracks) + tracks, chains=list(ch.chains) + new_chains,
                    takes=list(ch.takes) + [take])
        rebuild_rows(new)
        # Keep the parsed form: the log and the project store these objects' arrays.
        self.tracks, self.chains, self.name_, self.start, self.duration = tracks, chains, name, start, duration
        self.root = root
        return new

    def to_json(self) -> dict:
        out = {"op": self.name, "name": self.name_, "part": self.part, "start": self.start,
               "duration": self.duration,
               "tracks": [_track_json(t) if isinstance(t, MotionTrack) else t for t in self.tracks],
               "chains": [_chain_json(c) if isinstance(c, ChainBinding) else c for c in self.chains]}
        if self.layer is not None:
            out["layer"] = self.layer
        if self.root is not None:
            out["root"] = self.root
        return out


class SetTake(Op):
    """Mute or unmute the take named ``take`` (a muted take's chains drive nothing)."""
    name, keys = "set_take", ("take", "muted")

    def _apply(self, ch):
        i = next((i for i, t in enumerate(ch.takes) if t.name == self.take), None)
        if i is None:
            raise EditError(f"no take named {self.take!r} (takes: {', '.join(t.name for t in ch.takes) or 'none'})")
        if not isinstance(self.muted, bool):
            raise EditError("muted must be true or false")
        takes = list(ch.takes)
        takes[i] = dataclasses.replace(takes[i], muted=self.muted)
        new = clone(ch, takes=takes)
        rebuild_rows(new)
        return new


class RemoveTake(Op):
    """Delete the take named ``take``: its Take record, its tracks from the motion library and
    every chain that samples them (also on copies and pasted chains), so its motion is gone
    everywhere; the other takes keep theirs (their track indices are renumbered). Undo gives
    it back."""
    name, keys = "remove_take", ("take",)

    def _apply(self, ch):
        i = next((i for i, t in enumerate(ch.takes) if t.name == self.take), None)
        if i is None:
            raise EditError(f"no take named {self.take!r} (takes: {', '.join(t.name for t in ch.takes) or 'none'})")
        gone = set(ch.takes[i].tracks)
        renumber, kept = {}, []
        for k, tr in enumerate(ch.tracks):
            if k not in gone:
                renumber[k] = len(kept)
                kept.append(tr)
        chains = [dataclasses.replace(c, track=renumber[c.track]) for c in ch.chains if c.track not in gone]
        takes = [dataclasses.replace(t, tracks=[renumber[k] for k in t.tracks])
                 for j, t in enumerate(ch.takes) if j != i]
        new = clone(ch, tracks=kept, chains=chains, takes=takes)
        rebuild_rows(new)
        return new
