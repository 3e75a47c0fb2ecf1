"""Root motion: the source root's (hips') travel drives the whole target.

The source's mover is its topmost joint whose local translation changes during the clip (a
BVH's ROOT, a glTF animation's hips under a still armature node); its world position relative
to the clip's first frame is the travel ``delta(t)`` (F, 3). The target's skeleton roots get
``scale · delta(t)`` added to their local translations (they have no parent, so that is a
world translation): the whole character travels rigidly, its joint rotations untouched.

Modes: ``copy`` (scale 1: joint-by-joint driving of the same rig, names and units agree; the
mover's namesake on the target is put where the file has it, its first frame included),
``scale`` (the ratio of the target's hip height to the source's: the rest height above its
skeleton's lowest joint of the source's mover and of its namesake on the target, or the
target's root where it has none; both skeletons' rest heights where either is the lowest joint;
chain retargeting between bodies of any size and unit), ``off`` (nothing stored: every pose
exactly as without root motion). The default picks ``copy`` for joint-by-joint driving and
``scale`` for chains.

The travel is stored as plain lists in ``character.meta["root_motion"]`` so a project keeps
it and an export writes it (GLB translation channels, BVH root position channels). A live link's
travel (:class:`LiveRootMotion`) is recorded into each take (``Take.root``); the World plays the
takes' travel at the playhead (:func:`take_travel_at`; a bound live link's travel replaces it,
as it did while the take was recorded), and an export adds it to the clip's.
"""
from __future__ import annotations

import numpy as np

from animesh.engine.errors import UserError
from animesh.systems.fk import forward_kinematics
from animesh.systems.retarget.joints import is_joint_pair

MODES = ("off", "scale", "copy")
KEY = "root_motion"


def source_mover(clip) -> int:
    """Index of the source joint whose travel is the root motion: the shallowest joint whose
    local translation changes over the clip (positions streams: the first root)."""
    sk = clip.skeleton
    if clip.world_positions is not None or clip.local_translations is None:
        return int(sk.roots()[0])
    tr = np.asarray(clip.local_translations)
    moving = np.nonzero(np.ptp(tr, axis=0).max(axis=1) > 1e-9)[0] if len(tr) > 1 else np.zeros(0, int)
    if not len(moving):
        return int(sk.roots()[0])
    depth = np.zeros(sk.joint_count, int)
    for j in range(sk.joint_count):
        depth[j] = depth[sk.parent[j]] + 1 if sk.parent[j] >= 0 else 0
    return int(moving[np.argmin(depth[moving])])


def source_travel(clip, joint: int) -> np.ndarray:
    """(F, 3) world position of ``joint`` relative to the clip's first frame (NaN frames of a
    positions stream hold the last seen position)."""
    p = source_positions(clip, joint)
    return p - p[0]


def source_positions(clip, joint: int) -> np.ndarray:
    """(F, 3) world position of ``joint`` over the clip (NaN frames of a positions stream hold
    the last seen position; all zero when it is never seen)."""
    if clip.world_positions is not None:
        p = np.asarray(clip.world_positions[:, joint], np.float64).copy()
        seen = np.isfinite(p).all(axis=1)
        if not seen.any():
            return np.zeros_like(p)
        last = np.maximum.accumulate(np.where(seen, np.arange(len(p)), -1))
        p = p[np.where(last < 0, int(np.argmax(seen)), last)]
    else:
        p = forward_kinematics(clip.skeleton, None, clip.local_rotations, clip.local_translations)[0][:, joint]
    return p


def same_rig_start(clip, character, pairs, joint: int) -> np.ndarray:
    """(3,) where the source's mover is in the clip's first frame less where its namesake rests
    on the target, for ``copy`` of joint-by-joint driving: added to the travel, the target's
    mover is where the file puts it at every frame (a run whose hips sit lower than the bind
    pose plays as made), not where the bind pose has it. Zero when the mover has no namesake or
    the two are not one rig (a namesake's offset other than the mover's differs by more than
    1e-4 of the skeleton's size: a rig of other proportions keeps the travel from its own start)."""
    name = clip.skeleton.names[joint]
    target = next((t[0] for s, t in pairs if len(s) == 1 and len(t) == 1 and s[0] == name), None)
    if target is None or target not in character.skeleton.names:
        return np.zeros(3)
    src, tgt = clip.skeleton, character.skeleton
    size = max(float(np.abs(tgt.offset).max()), 1e-12)
    for s, t in pairs:
        if len(s) == 1 and len(t) == 1 and s[0] != name and s[0] in src.names and t[0] in tgt.names:
            if np.abs(src.offset[src.index(s[0])] - tgt.offset[tgt.index(t[0])]).max() > 1e-4 * size:
                return np.zeros(3)
    rest = forward_kinematics(character.skeleton, character.modeling)[0][character.skeleton.index(target)]
    start = source_positions(clip, joint)[0]
    return (np.asarray(start, np.float64) - np.asarray(rest, np.float64)) if np.isfinite(start).all() else np.zeros(3)


def _hip_height(positions: np.ndarray, joint: int) -> float | None:
    """Rest height of ``joint`` above the skeleton's lowest joint; None where it is (about)
    the lowest (a root node on the floor)."""
    h = float(positions[joint, 1] - positions[:, 1].min())
    return h if h > 1e-9 * max(float(np.ptp(positions, axis=0).max()), 1e-300) else None


def _height(positions: np.ndarray) -> float:
    return float(np.ptp(positions[:, 1])) or float(np.ptp(positions, axis=0).max())


def target_hip(source_skeleton, mover: int, character) -> int:
    """The target joint whose height stands for the target's hips: the mover's namesake where
    the target has one, else the target skeleton's root (which the travel moves)."""
    name = source_skeleton.names[mover]
    names = character.skeleton.names
    return names.index(name) if name in names else int(character.skeleton.roots()[0])


def hip_scale(source_positions, mover: int, target_positions, target_joint: int) -> float:
    """Target hip height over source hip height, each above its skeleton's lowest joint; where
    either is (about) the lowest joint, the skeletons' heights instead, for both (a ratio of a
    hip height to a whole height would be neither). 1.0 when there is nothing to measure."""
    src = np.asarray(source_positions, np.float64)
    tgt = np.asarray(target_positions, np.float64)
    hs, ht = _hip_height(src, mover), _hip_height(tgt, target_joint)
    if hs is None or ht is None:
        hs, ht = _height(src), _height(tgt)
    if not (hs > 0 and ht > 0 and np.isfinite(hs) and np.isfinite(ht)):
        return 1.0
    return ht / hs


def travel_scale(clip, character, joint: int) -> float:
    """Target hip height over source hip height (:func:`hip_scale`; see the module docstring)."""
    src = forward_kinematics(clip.skeleton)[0] if clip.world_positions is None else \
        np.nan_to_num(clip.world_positions[0])
    tgt = forward_kinematics(character.skeleton, character.modeling)[0]
    return hip_scale(src, joint, tgt, target_hip(clip.skeleton, joint, character))


def attach_root_motion(character, clip, pairs, mode: str | None = None) -> str | None:
    """Store the clip's root travel on ``character`` for its bound ``pairs`` (None mode: copy
    when every pair is joint by joint, else scale). Returns a one-line note, or None for off."""
    if mode is not None and mode not in MODES:
        raise UserError(f"--root-motion {mode!r}: use off, scale or copy")
    # A new dict each time: a character copied from a cached one shares its meta.
    character.meta = {k: v for k, v in character.meta.items() if k != KEY}
    if mode == "off" or clip is None or not pairs:
        return None
    if mode is None:
        mode = "copy" if all(is_joint_pair(p) for p in pairs) else "scale"
    joint = source_mover(clip)
    delta = source_travel(clip, joint)
    if mode == "copy":
        delta = delta + same_rig_start(clip, character, pairs, joint)
    scale = 1.0 if mode == "copy" else travel_scale(clip, character, joint)
    times = np.asarray(clip.times, np.float64) - float(clip.times[0])
    character.meta = dict(character.meta)
    character.meta[KEY] = {"mode": mode, "source_joint": clip.skeleton.names[joint], "scale": float(scale),
                           "times": times.tolist(), "travel": delta.tolist()}
    reach = float(np.linalg.norm(delta[:, [0, 2]], axis=1).max()) * scale if len(delta) else 0.0
    return (f"root motion {mode}: {clip.skeleton.names[joint]}'s travel × {scale:.4g} moves the target "
            f"(up to {reach:.3g} across the floor)")


def _interp_travel(t: np.ndarray, d: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(T, 3) travel ``d`` (F, 3) known at times ``t`` (F,), linear between, held past the ends."""
    if len(t) < 2:
        return np.repeat(d[:1], len(q), axis=0) if len(d) else np.zeros((len(q), 3))
    return np.stack([np.interp(q, t, d[:, k]) for k in range(3)], axis=1)


def travel_at(character, times) -> np.ndarray | None:
    """(T, 3) world travel of the target at timeline ``times``: the bound clip's scaled travel
    (linear between its frames, held past its ends) plus the travel its takes recorded
    (:func:`take_travel_at`) — or None when the character has neither."""
    rm = character.meta.get(KEY)
    out = take_travel_at(character, times)
    if not rm:
        return out
    q = np.atleast_1d(np.asarray(times, np.float64))
    clip = _interp_travel(np.asarray(rm["times"], np.float64),
                          np.asarray(rm["travel"], np.float64).reshape(-1, 3) * float(rm["scale"]), q)
    return clip if out is None else clip + out


def take_travel_at(character, times) -> np.ndarray | None:
    """(T, 3) root travel the character's unmuted takes recorded, at timeline ``times``, or None
    when no take recorded any. The root follows one take at a time: the topmost (latest layer)
    take whose span covers the time, at its take time; where none covers it, the take that ended
    last before it holds its last travel (the character stays where it stopped); before every
    take, the first one's first."""
    takes = [t for t in character.takes if t.root is not None and not t.muted and len(t.root)]
    if not takes:
        return None
    q = np.atleast_1d(np.asarray(times, np.float64))
    spans = [(character.take_start(t), character.take_start(t) + float(t.duration)) for t in takes]
    first = min(range(len(takes)), key=lambda i: spans[i][0])
    out = np.broadcast_to(takes[first].root[0, 1:], (len(q), 3)).copy()
    for i in sorted(range(len(takes)), key=lambda i: spans[i][1]):  # ended before: the last one wins
        out[q > spans[i][1]] = takes[i].root[-1, 1:]
    eps = 1e-9
    for i in sorted(range(len(takes)), key=lambda i: (takes[i].layer, i)):  # the topmost covering wins
        s, e = spans[i]
        inside = (q >= s - eps) & (q <= e + eps)
        if inside.any():
            out[inside] = _interp_travel(takes[i].root[:, 0], takes[i].root[:, 1:], q[inside] - s)
    return out


def slice_travel(root: np.ndarray | None, a: float, b: float) -> np.ndarray | None:
    """The rows of a take's root travel (F, 4) between take times ``a`` and ``b``, the ends
    interpolated, with times from ``a`` (a split or trimmed take keeps the travel of its
    frames); None stays None."""
    if root is None:
        return None
    t = root[:, 0]
    keep = (t > a) & (t < b)
    ends = np.concatenate([[a, b], _interp_travel(t, root[:, 1:], np.array([a, b])).T.ravel()]).reshape(4, 2).T
    rows = np.concatenate([ends[:1], root[keep], ends[1:]]) if b > a else ends[:1]
    rows = rows.copy()
    rows[:, 0] -= a
    return rows


def root_translations(character, times) -> np.ndarray | None:
    """(T, J, 3) local translations with the root motion on the skeleton's roots, or None."""
    d = travel_at(character, times)
    if d is None:
        return None
    sk = character.skeleton
    out = np.broadcast_to(sk.offset, (len(d),) + sk.offset.shape).copy()
    for r in sk.roots():
        out[:, r] += d
    return out


def shift_positions(character, times, world_positions) -> np.ndarray:
    """World positions (T, J, 3) with the root motion added (every joint hangs from a root, so
    the whole pose moves by the travel); the same array when there is none."""
    d = travel_at(character, times)
    if d is None:
        return world_positions
    return world_positions + d[:, None, :]


class LiveRootMotion:
    """Root motion of a live link (a session's source): the source mover's world position
    relative to where it was first seen, times the mode's scale (``copy`` 1, ``scale`` the
    ratio of hip heights as :func:`travel_scale`), is ``travel`` (3,), which the puppet adds to
    the target's skeleton roots every tick. The mover is the clip's (:func:`source_mover`)
    for a recorded stream, else the source skeleton's first root. ``start`` (3,) the travel it
    goes on from (a kiosk creature handed from one performer to the next stays where it is)."""

    def __init__(self, mode: str, source_skeleton, character, mover: int | None = None, start=None) -> None:
        if mode not in MODES or mode == "off":
            raise UserError(f"root_motion {mode!r}: use scale or copy (off attaches none)")
        self.mode = mode
        self.skeleton = source_skeleton
        self.mover = int(source_skeleton.roots()[0]) if mover is None else int(mover)
        self._target = forward_kinematics(character.skeleton, character.modeling)[0]
        self._target_hip = target_hip(source_skeleton, self.mover, character)
        self.roots = np.asarray(character.skeleton.roots(), np.int64)
        self.rest_offsets = character.skeleton.offset[self.roots].copy()
        self.first: np.ndarray | None = None
        self.scale = 1.0
        self.start = np.zeros(3) if start is None else np.asarray(start, np.float64).reshape(3).copy()
        self.travel = self.start.copy()
        self.box: np.ndarray | None = None  # (3,) half-extents the travel is kept within (a kiosk's stage)

    def update(self, world_positions, rotations_source: bool) -> None:
        """Take a source frame's world positions (J, 3); a mover not seen holds the travel."""
        p = np.asarray(world_positions[self.mover], np.float64)
        if not np.isfinite(p).all():
            return
        if self.first is None:
            self.first = p.copy()
            if self.mode == "scale":
                rest = forward_kinematics(self.skeleton)[0] if rotations_source else np.nan_to_num(world_positions)
                self.scale = hip_scale(rest, self.mover, self._target, self._target_hip)
        self.travel = self.start + (p - self.first) * self.scale
        if self.box is not None:
            self.travel = np.clip(self.travel, -self.box, self.box)

    def setting(self) -> dict:
        """What a project stores of it."""
        return {"mode": self.mode, "source_joint": self.skeleton.names[self.mover], "scale": float(self.scale)}


class TravelGlide:
    """A released travel easing back to where the takes put the character: the shown travel
    minus the takes' at release (``offset`` (3,)) fades out with a smoothstep over ``seconds``
    of engine time from ``start``, so a creature nobody drives any more walks home instead of
    jumping (the kiosk, when the last child leaves)."""

    def __init__(self, offset, start: float, seconds: float) -> None:
        if not seconds > 0:
            raise UserError(f"travel glide: seconds must be > 0, got {seconds!r}")
        self.offset = np.asarray(offset, np.float64).reshape(3).copy()
        self.start, self.seconds = float(start), float(seconds)

    def at(self, t: float) -> np.ndarray | None:
        """The offset (3,) still shown at engine time ``t``; None once home."""
        s = (float(t) - self.start) / self.seconds
        if s >= 1.0:
            return None
        s = max(s, 0.0)
        return self.offset * (1.0 - s * s * (3.0 - 2.0 * s))
