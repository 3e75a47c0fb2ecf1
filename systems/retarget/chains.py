"""Retargeting (paper §5, DESIGN §4): source chains become MotionTracks, target chains sample them.

A MotionTrack stores, per frame, the cumulative rotations ``Q_j`` of a source chain in the
chain's basis; ``q(s, t)`` slerps them along the chain's unit arc length and linearly in time.
Target bone k gets ``R_k = q(u_k)^-1 · q(u_{k+1})`` in its chain's basis, so its accumulated
rotation is ``q(u_{k+1})``, mapped into world space by the target basis.
"""
from __future__ import annotations


import numpy as np

from animesh.components import quat
from animesh.components.binding import ChainBinding, empty_bindings
from animesh.components.motion import Clip, MotionTrack
from animesh.systems.fk import forward_kinematics
from animesh.systems.kernels.resampled import resample_nodes_kernel, sample_nodes_kernel
from animesh.systems.kernels.sampling import sample_bindings_kernel
from animesh.systems.retarget import body_frame
from animesh.systems.retarget.joints import bind_joint_pairs, is_joint_pair

DEFAULT_VIEW = np.array([0.0, 0.0, -1.0])
DEFAULT_UP = np.array([0.0, 1.0, 0.0])


def chain_params(rest_positions) -> np.ndarray:
    """Unit arc-length parameters (K+1,) of a polyline (K+1, 3); zero-length bones get an
    equal share so the parameters still rise strictly."""
    p = np.asarray(rest_positions, np.float64)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    total = seg.sum()
    if total <= 1e-12 or np.any(seg <= 1e-12 * max(total, 1e-12)):
        seg = seg + max(total, 1.0) * 1e-6
        total = seg.sum()
    s = np.concatenate([[0.0], np.cumsum(seg) / total])
    s[-1] = 1.0
    return s


def chain_basis(rest_positions, view=DEFAULT_VIEW, up=DEFAULT_UP, flip_y: bool = False):
    """Basis of a chain (DESIGN §4): z along the first bone, y ⊥ z and ⊥ the view direction with
    y·up > 0, x = y × z. Returns (basis (3, 3) with columns x, y, z, warning or None). When the
    first bone is parallel to the view the basis falls back to up projected off z."""
    p = np.asarray(rest_positions, np.float64)
    view = np.asarray(view, np.float64) / np.linalg.norm(view)
    up = np.asarray(up, np.float64) / np.linalg.norm(up)
    z = p[1] - p[0]
    if np.linalg.norm(z) < 1e-12:
        z = p[-1] - p[0]
    if np.linalg.norm(z) < 1e-12:
        raise ValueError("chain has zero length: no basis")
    z = z / np.linalg.norm(z)
    warning = None
    y = np.cross(view, z)
    if np.linalg.norm(y) < 1e-6:
        warning = "the chain's first bone points along the view direction: basis taken from the up vector"
        y = up - np.dot(up, z) * z
        if np.linalg.norm(y) < 1e-6:
            fwd = view if abs(np.dot(view, z)) < 0.99 else np.array([1.0, 0.0, 0.0])
            y = fwd - np.dot(fwd, z) * z
    y = y / np.linalg.norm(y)
    if np.dot(y, up) < 0:
        y = -y
    if flip_y:
        y = -y
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=1), warning


def first_seen(chain_positions) -> int:
    """The first frame in which every joint of a chain has a position ((F, K+1, 3) → index):
    the rest pose of a positions stream is the pose held when the chain is first seen."""
    seen = np.isfinite(chain_positions).all(axis=(1, 2))
    return int(np.argmax(seen)) if seen.any() else -1


def held_positions(chain_positions, names=()) -> np.ndarray:
    """(F, K+1, 3) chain positions with the frames where a joint is absent (NaN) holding the
    last frame where the whole chain was seen (before it was first seen: that frame). A chain
    never seen whole raises ValueError."""
    p = np.asarray(chain_positions, np.float64)
    seen = np.isfinite(p).all(axis=(1, 2))
    if not seen.any():
        what = f"{names[0]}..{names[-1]}" if len(names) else "chain"
        raise ValueError(f"source chain {what} is absent in every frame (the device never saw it)")
    if seen.all():
        return p
    last = np.maximum.accumulate(np.where(seen, np.arange(len(p)), -1))
    last = np.where(last < 0, int(np.argmax(seen)), last)
    return p[last]


def path_indices(skeleton, names) -> tuple[np.ndarray, bool]:
    """Joint indices of a source path (names root→tip, each joint next to the next in the tree,
    either way) and whether it runs parent→child throughout. A path that runs child→parent
    somewhere (a chain a match found from a head down to the hips) is still a polyline of
    bones: its motion is read from the joints' world positions, not their rotations."""
    idx = np.array([skeleton.index(n) for n in names], dtype=np.int32)
    if len(idx) < 2:
        raise ValueError("a chain needs at least two joints")
    down = True
    for a, b in zip(idx[:-1], idx[1:]):
        if skeleton.parent[b] == a:
            continue
        if skeleton.parent[a] != b:
            raise ValueError(f"{skeleton.names[a]!r} → {skeleton.names[b]!r} is not a bone")
        down = False
    return idx, down


def _basis_quat(basis) -> np.ndarray:
    return quat.from_matrix(basis)


def _world_rotations(clip: Clip, frames=None):
    """World positions (F, J, 3) and rotations (F, J, 4) of a rotation clip."""
    sk = clip.skeleton
    rots = clip.local_rotations if frames is None else clip.local_rotations[frames]
    trans = clip.local_translations if frames is None else clip.local_translations[frames]
    return forward_kinematics(sk, None, rots, trans)


def cumulative_rotations(world_delta, basis) -> np.ndarray:
    """(F, K, 4) world-space deltas of the chain's bones → (F, K+1, 4) Q in the basis."""
    b = _basis_quat(basis)
    q = quat.multiply(quat.conjugate(b), quat.multiply(world_delta, b))
    f = q.shape[0]
    out = np.empty((f, q.shape[1] + 1, 4))
    out[:, 0] = quat.IDENTITY
    out[:, 1:] = q
    return quat.normalize(out)


def track_from_clip(clip: Clip, chain_names, view=DEFAULT_VIEW, up=DEFAULT_UP, rest_frame=None,
                    flip_y: bool = False, name: str = "", basis=None) -> MotionTrack:
    """MotionTrack of a source chain (K+1 joint names root→tip) of ``clip``.

    The rest pose is the zero-rotation pose (the offsets) of a rotation clip, or frame 0 of a
    position clip, unless ``rest_frame`` names a frame. Q_{j+1}(t) is the world rotation of
    source bone j from its rest orientation: G_j(t) · G_j(rest)^-1 for rotation clips, the
    shortest arc between the rest and current bone directions for position clips and for a
    path that runs child→parent somewhere (see :func:`path_indices`). ``basis`` (3, 3): a given
    basis instead of the chain's (a body frame, :mod:`systems.retarget.body_frame`)."""
    sk = clip.skeleton
    idx, down = path_indices(sk, list(chain_names))
    world_positions = clip.world_positions
    if world_positions is None and not down:
        # A path against parent→child: its bones' directions come from the joints' positions.
        world_positions, _ = _world_rotations(clip)
    if world_positions is not None:
        pos = held_positions(world_positions[:, idx], chain_names)
        if rest_frame is None and clip.world_positions is None:
            rest_pos = forward_kinematics(sk)[0][idx]
        else:
            r = first_seen(world_positions[:, idx]) if rest_frame is None else int(rest_frame)
            rest_pos = pos[r]
        d_rest = np.diff(rest_pos, axis=0)
        d_now = np.diff(pos, axis=1)
        delta = quat.between(np.broadcast_to(d_rest, d_now.shape), d_now)
    else:
        wp, wr = _world_rotations(clip)
        if rest_frame is None:
            rest_pos, rest_rot = forward_kinematics(sk)
        else:
            rest_pos, rest_rot = wp[int(rest_frame)], wr[int(rest_frame)]
        rest_pos = rest_pos[idx]
        g_rest = rest_rot[idx[:-1]]
        delta = quat.multiply(wr[:, idx[:-1]], quat.conjugate(g_rest)[None])
    basis = chain_basis(rest_pos, view, up, flip_y)[0] if basis is None else np.asarray(basis, np.float64)
    return MotionTrack(times=clip.times - clip.times[0], params=chain_params(rest_pos), basis=basis,
                       rotations=cumulative_rotations(delta, basis), source_joints=list(chain_names),
                       name=name or f"{clip.name}:{chain_names[0]}..{chain_names[-1]}")


def sample_track(track: MotionTrack, u, t) -> np.ndarray:
    """q(u, t) for parameters u (N,) at time t → (N, 4), in the track's basis."""
    u = np.atleast_1d(np.asarray(u, np.float64))
    rows = empty_bindings(len(u))
    rows["joint"] = np.arange(len(u))
    rows["u0"] = 0.0
    rows["u1"] = u
    out = _run_sampling(np.array([float(t)]), rows, [track], len(u))
    return out[0]


class TrackPack:
    """The motion library flattened once for the sampling kernel (rebuild after edits):
    ``arrays`` = (times, time_start, time_end, params, param_start, param_end, rots, rot_start)."""

    def __init__(self, tracks):
        tracks = list(tracks)
        if not tracks:
            z = np.zeros(1, np.int64)
            self.arrays = (np.zeros(1), z, z + 1, np.array([0.0, 1.0]), z, z + 2, np.zeros((1, 4)), z)
            return
        nt = np.array([len(tr.times) for tr in tracks], np.int64)
        nk = np.array([len(tr.params) for tr in tracks], np.int64)
        t_start = np.concatenate([[0], np.cumsum(nt)[:-1]]).astype(np.int64)
        p_start = np.concatenate([[0], np.cumsum(nk)[:-1]]).astype(np.int64)
        r_start = np.concatenate([[0], np.cumsum(nt * nk)[:-1]]).astype(np.int64)
        self.arrays = (np.concatenate([tr.times for tr in tracks]), t_start, t_start + nt,
                       np.concatenate([tr.params for tr in tracks]), p_start, p_start + nk,
                       np.ascontiguousarray(np.concatenate([tr.rotations.reshape(-1, 4) for tr in tracks])), r_start)


def _run_sampling(clock, rows, tracks, joint_count, pack: TrackPack | None = None):
    clock = np.ascontiguousarray(clock, np.float64)
    out = np.zeros((len(clock), joint_count, 4))
    out[..., 3] = 1.0
    if len(rows) == 0:
        return out
    sample_bindings_kernel(clock, np.ascontiguousarray(rows["joint"]), np.ascontiguousarray(rows["track"]),
                     np.ascontiguousarray(rows["u0"]), np.ascontiguousarray(rows["u1"]),
                     np.ascontiguousarray(rows["frame"]), np.ascontiguousarray(rows["time_offset"]),
                     *(pack or TrackPack(tracks)).arrays, out)
    return out


def _rest_world(character):
    """World pose with modeling rotations and no animation."""
    return forward_kinematics(character.skeleton, character.modeling)


def chain_rows(character, chain: ChainBinding) -> np.ndarray:
    """Binding rows of one chain: one per bone, rotated by the bone's start joint."""
    sk = character.skeleton
    idx = sk.chain(chain.target_joints)
    k = len(idx) - 1
    rows = empty_bindings(k)
    rows["joint"] = idx[:-1]
    rows["track"] = chain.track
    rows["u0"] = chain.params[:-1]
    rows["u1"] = chain.params[1:]
    rows["frame"] = chain.frames
    rows["time_offset"] = chain.time_offset
    rows["layer"] = chain.layer
    rows["chain_id"] = chain.chain_id
    return rows


def rebuild_rows(character) -> None:
    """Recompute ``character.bindings`` from ``character.chains``, ordered by layer then chain;
    the chains of muted takes get no rows."""
    muted = character.muted_tracks()
    chains = sorted((c for c in character.chains if c.track not in muted), key=lambda c: (c.layer, c.chain_id))
    parts = [chain_rows(character, c) for c in chains]
    character.bindings = np.concatenate(parts) if parts else empty_bindings(0)


def bind_chain(character, target_names, track_index: int, params=None, view=DEFAULT_VIEW, up=DEFAULT_UP,
               time_offset: float = 0.0, layer: int = 0, flip_y: bool = False, basis=None) -> ChainBinding:
    """Bind a target chain (joint names root→tip) to ``character.tracks[track_index]``.

    The target basis and the per-bone frames are fixed now, from the current modeling pose and
    the given camera, so the motion keeps one meaning for the whole recording. ``params`` are
    the chain's u values on the track (default: its own unit arc length, the whole track);
    ``basis`` (3, 3) a given chain basis instead of the camera's (a symmetric copy's,
    :mod:`systems.retarget.symmetry`)."""
    sk = character.skeleton
    idx = sk.chain(list(target_names))
    if not 0 <= track_index < len(character.tracks):
        raise ValueError(f"no track {track_index} in the motion library")
    pos, rot = _rest_world(character)
    if basis is None:
        basis, warning = chain_basis(pos[idx], view, up, flip_y)
    else:
        basis, warning = np.asarray(basis, np.float64), None
    u = chain_params(pos[idx]) if params is None else np.asarray(params, np.float64)
    if u.shape != (len(idx),) or np.any(np.diff(u) < 0) or u.min() < 0 or u.max() > 1:
        raise ValueError("chain params must rise within [0, 1], one per chain joint")
    b = _basis_quat(basis)
    frames = quat.multiply(quat.conjugate(b)[None], rot[idx[:-1]])
    cid = max([c.chain_id for c in character.chains], default=-1) + 1
    chain = ChainBinding(chain_id=cid, track=int(track_index), target_joints=list(target_names), params=u,
                         basis=basis, frames=frames, time_offset=float(time_offset), layer=int(layer),
                         source_joints=list(character.tracks[track_index].source_joints))
    character.chains.append(chain)
    if warning:
        character.meta.setdefault("warnings", []).append(f"{target_names[0]}..{target_names[-1]}: {warning}")
    rebuild_rows(character)
    return chain


class NodePack:
    """A character's bindings with their tracks resampled at the bound nodes' parameters: one
    spatial slerp per node and frame, done once, so sampling a tick slerps each node in time
    only (the same values as sampling the tracks directly, bit for bit)."""

    def __init__(self, rows, tracks):
        self.tracks = TrackPack(tracks)
        times, t_start, t_end, params, p_start, p_end, rots, r_start = self.tracks.arrays
        nodes: dict[tuple[int, float], int] = {}
        node0 = np.empty(len(rows), np.int64)
        node1 = np.empty(len(rows), np.int64)
        for i, r in enumerate(rows):
            for arr, u in ((node0, r["u0"]), (node1, r["u1"])):
                arr[i] = nodes.setdefault((int(r["track"]), float(u)), len(nodes))
        keys = list(nodes)
        node_track = np.array([k for k, _ in keys], np.int64)
        node_u = np.array([u for _, u in keys], np.float64)
        counts = (t_end - t_start)[node_track] if len(keys) else np.zeros(0, np.int64)
        node_start = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64) if len(keys) else counts
        self.node_q = np.zeros((int(counts.sum()), 4))
        if len(keys):
            resample_nodes_kernel(params, p_start, p_end, rots, r_start, (t_end - t_start).astype(np.int64),
                            node_track, node_u, node_start, self.node_q)
        self.node0, self.node1, self.node_start = node0, node1, node_start
        self.rows = rows
        self._joint = np.ascontiguousarray(rows["joint"])
        self._track = np.ascontiguousarray(rows["track"])
        self._frame = np.ascontiguousarray(rows["frame"])
        self._offset = np.ascontiguousarray(rows["time_offset"])

    def sample_into(self, clock, out) -> None:
        """Right-multiply every row's animation rotation at the times ``clock`` (T,) onto
        ``out`` (T, J, 4) (identity where nothing else drives a joint). Allocates nothing."""
        if len(self.rows):
            times, t_start, t_end = self.tracks.arrays[:3]
            sample_nodes_kernel(clock, self._joint, self.node0, self.node1, self._track, self._frame, self._offset,
                                times, t_start, t_end, self.node_start, self.node_q, out)

    def sample(self, clock, joint_count: int) -> np.ndarray:
        out = np.zeros((len(clock), joint_count, 4))
        out[..., 3] = 1.0
        self.sample_into(np.ascontiguousarray(clock, np.float64), out)
        return out


_PACKS: list = []   # (bindings, tracks, track count, NodePack), the most recent first
PACK_CACHE_SIZE = 8


def node_pack(character) -> NodePack:
    """The NodePack of a character's bindings and tracks, from the last PACK_CACHE_SIZE packs
    made: repeated sampling of one character resamples its tracks once, and the characters an
    edit log keeps for undo hold no packs of their own. An entry holds its bindings and tracks
    (so they cannot be freed and their identity reused) and is found by identity: an edit makes
    new arrays and lists, never changes these in place."""
    bindings, tracks = character.bindings, character.tracks
    for i, (b, t, n, pack) in enumerate(_PACKS):
        if b is bindings and t is tracks and n == len(tracks):
            if i:
                _PACKS.insert(0, _PACKS.pop(i))
            return pack
    pack = NodePack(bindings, tracks)
    _PACKS.insert(0, (bindings, tracks, len(tracks), pack))
    del _PACKS[PACK_CACHE_SIZE:]
    return pack


def animation_at(character, t) -> np.ndarray:
    """Animation rotations (J, 4) at time t, or (T, J, 4) for an array of times."""
    clock = np.ascontiguousarray(np.atleast_1d(np.asarray(t, np.float64)))
    out = node_pack(character).sample(clock, character.skeleton.joint_count)
    return out if np.ndim(t) else out[0]


def pose_at(character, t):
    """World positions and rotations of ``character`` at time(s) t."""
    return forward_kinematics(character.skeleton, character.modeling, animation_at(character, t))


def bind_clip_chains(character, clip: Clip, pairs, view=DEFAULT_VIEW, up=DEFAULT_UP, flip_y: bool = False,
                     swing: str = "view"):
    """For each (source chain names, target chain names) pair: a track from ``clip`` added to
    the library and the target chain bound to it. Pairs of single joints (``(["LeftArm"],
    ["mixamorig:LeftArm"])``) are bound joint by joint (:mod:`systems.retarget.joints`; there is
    no chain basis to flip). ``swing``: "view" (the chain bases of DESIGN §4), "body" (both
    bodies' own frames: a leg's fore-aft swing stays in the character's fore-aft plane) or
    "auto" (the body frame for the chains whose view bases would turn it sideways),
    :mod:`systems.retarget.body_frame`. Returns the ChainBindings."""
    if swing not in body_frame.SWINGS:
        raise ValueError(f"swing {swing!r}: one of {', '.join(body_frame.SWINGS)}")
    out = []
    singles = [p for p in pairs if is_joint_pair(p)]
    if singles:
        out += bind_joint_pairs(character, clip, singles)
        rebuild_rows(character)
    chained = [p for p in pairs if not is_joint_pair(p)]
    frames = rest = None
    if swing != "view" and chained:
        performer = body_frame.source_frame(view, up)
        frames = (performer, body_frame.character_frame(character, performer))
        rest, _ = _rest_world(character)
    for src, tgt in chained:
        # The flip is the target's: flipping both bases would cancel out.
        track = track_from_clip(clip, src, view, up)
        basis = None
        if frames is not None:
            own = chain_basis(rest[character.skeleton.chain(list(tgt))], view, up, flip_y)[0]
            if swing == "body" or not body_frame.keeps_swing(track.basis, own, *frames):
                track = track_from_clip(clip, src, view, up, basis=frames[0])
                basis = frames[1]
        character.tracks.append(track)
        out.append(bind_chain(character, tgt, len(character.tracks) - 1, view=view, up=up, flip_y=flip_y,
                              basis=basis))
    return out
