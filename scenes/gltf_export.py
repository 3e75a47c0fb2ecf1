"""Export of an animated character: glTF binary (``.glb``) and BVH.

What is written is a :class:`SampledPoses` — times and the *full* local rotation of every joint
(``rest · modeling · animation``, what FK composes) and local translations. The GLB holds the
skinned mesh (POSITION, NORMAL, COLOR_0 when the skin has colours, JOINTS_0 as unsigned short,
WEIGHTS_0 as float), the skin with its inverse bind matrices, the joints as nodes with their rest
TRS, and one animation: a rotation channel per joint and a translation channel for every root and
every joint whose translation moves, sampled at ``fps``, quaternions on one hemisphere from key to
key. Layout follows the glTF 2.0 rules the Khronos validator checks (4-byte alignment, padded
chunks, bufferView targets, accessor bounds).
"""
from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from animesh.components import quat
from animesh.components.character import Character
from animesh.components.motion import Clip
from animesh.components.skeleton import Skeleton
from animesh.devices.bvh import write_bvh
from animesh.engine.errors import UserError
from animesh.engine.fileio import atomic_write

ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
FLOAT, USHORT, UINT = 5126, 5123, 5125


@dataclass
class SampledPoses:
    """times : (T,) float64 seconds, increasing; local_rotations : (T, J, 4) float64 full local
    rotations (x, y, z, w); local_translations : (T, J, 3) float64 local translations."""

    times: np.ndarray
    local_rotations: np.ndarray
    local_translations: np.ndarray

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=np.float64).reshape(-1)
        t = len(self.times)
        self.local_rotations = np.asarray(self.local_rotations, dtype=np.float64).reshape(t, -1, 4)
        self.local_translations = np.asarray(self.local_translations, dtype=np.float64).reshape(t, -1, 3)
        if self.local_rotations.shape[1] != self.local_translations.shape[1]:
            raise ValueError("rotations and translations disagree on the joint count")
        if t and np.any(np.diff(self.times) <= 0):
            raise ValueError("pose times must increase strictly")


def poses_from_clip(character: Character, clip: Clip) -> SampledPoses:
    """Full local rotations ``rest · modeling · clip`` of a clip of the character's skeleton."""
    sk = character.skeleton
    if clip.skeleton.joint_count != sk.joint_count:
        raise UserError(f"clip {clip.name!r} has {clip.skeleton.joint_count} joints, "
                        f"character {character.name!r} has {sk.joint_count}")
    base = quat.multiply(sk.rest_rotation, character.modeling)
    return SampledPoses(clip.times, quat.multiply(base[None], clip.local_rotations), clip.local_translations)


def steps_in(duration: float, rate: float) -> int:
    """Whole steps of 1/``rate`` in ``duration``, counting the last one when rounding alone
    leaves it short: a 30 fps file writes its frame time rounded (0.033333), and 194 of those
    fall 0.002 frames short of 194 steps. Short by at most a ten-thousandth of the count (and
    a thousandth of a step) counts as reached; the extra sample then lies that little past the
    end and takes the last pose."""
    x = float(duration) * float(rate)
    return int(np.floor(x + max(1e-3, 1e-4 * x)))


def resample(poses: SampledPoses, fps: float, keep_end: bool = True) -> SampledPoses:
    """Poses at ``t0 + k / fps`` up to the last time (kept as a final key when ``keep_end`` and
    off the grid), slerp / lerp between keys."""
    if fps <= 0:
        raise UserError(f"--fps must be positive, got {fps}")
    t = poses.times
    if len(t) < 2:
        return poses
    n = steps_in(t[-1] - t[0], fps) + 1
    out = t[0] + np.arange(n) / fps
    if keep_end and t[-1] - out[-1] > 1e-3 / fps:
        out = np.append(out, t[-1])
    if len(out) == len(t) and np.allclose(out, t, atol=1e-9):
        return poses
    k = np.clip(np.searchsorted(t, out, side="right") - 1, 0, len(t) - 2)
    u = np.clip((out - t[k]) / (t[k + 1] - t[k]), 0.0, 1.0)
    r = poses.local_rotations
    rot = quat.slerp(r[k], r[k + 1], np.broadcast_to(u[:, None], r[k].shape[:2]))
    tr = poses.local_translations
    trans = tr[k] + u[:, None, None] * (tr[k + 1] - tr[k])
    return SampledPoses(out, rot, trans)


def continuous(q: np.ndarray) -> np.ndarray:
    """(T, J, 4) unit quaternions with signs flipped so consecutive keys have q_t · q_{t-1} >= 0."""
    q = quat.normalize(q)
    if len(q) < 2:
        return q
    neg = np.sum(q[1:] * q[:-1], axis=-1) < 0
    # Flipping key t changes the sign of both its dots, so the flip state is a running parity.
    parity = np.concatenate([np.zeros((1,) + neg.shape[1:], dtype=bool), np.cumsum(neg, axis=0) % 2 == 1])
    return np.where(parity[..., None], -q, q)


class _Bin:
    """Collects binary data into one buffer; every view starts 4-byte aligned."""

    def __init__(self):
        self.parts: list[bytes] = []
        self.size = 0
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(self, a: np.ndarray, ctype: int, typ: str, target: int | None = None, bounds: bool = False) -> int:
        data = np.ascontiguousarray(a).tobytes()
        view = {"buffer": 0, "byteOffset": self.size, "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self.views.append(view)
        self.parts.append(data)
        self.size += len(data)
        pad = (-self.size) % 4
        if pad:
            self.parts.append(b"\0" * pad)
            self.size += pad
        count = a.shape[0]
        acc = {"bufferView": len(self.views) - 1, "componentType": ctype, "count": int(count), "type": typ}
        if bounds:
            flat = a.reshape(count, -1)
            cast = float if ctype == FLOAT else int
            acc["min"] = [cast(x) for x in flat.min(axis=0)]
            acc["max"] = [cast(x) for x in flat.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def _clean_influences(joints: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joints with duplicate entries merged, zero weights on joint 0, float32 sums of 1."""
    j = joints.astype(np.int64).copy()
    w = np.maximum(weights.astype(np.float64), 0.0)
    for a in range(4):
        for b in range(a + 1, 4):
            same = (j[:, a] == j[:, b]) & (w[:, b] > 0)
            w[same, a] += w[same, b]
            w[same, b] = 0.0
    tot = w.sum(axis=1, keepdims=True)
    w = np.where(tot > 0, w / np.where(tot > 0, tot, 1.0), np.array([1.0, 0, 0, 0]))
    j[w == 0] = 0
    w32 = w.astype(np.float32)
    big = np.argmax(w32, axis=1)
    rows = np.arange(len(w32))
    # Float32 rounding can leave the sum a few ulps off 1: give the remainder to the largest.
    w32[rows, big] += np.float32(1.0) - w32.sum(axis=1, dtype=np.float32)
    return j.astype(np.uint16), w32


def glb_document(character: Character, poses: SampledPoses | None, name: str = "animesh") -> tuple[dict, bytes]:
    """The glTF JSON document and its binary buffer for ``character`` animated by ``poses``."""
    sk = character.skeleton
    jn = sk.joint_count
    b = _Bin()
    children: list[list[int]] = [[] for _ in range(jn)]
    for i in range(jn):
        if sk.parent[i] >= 0:
            children[int(sk.parent[i])].append(i)
    rest = quat.normalize(quat.multiply(sk.rest_rotation, character.modeling))
    nodes = []
    for i in range(jn):
        nd = {"name": sk.names[i], "translation": [float(x) for x in sk.offset[i]],
              "rotation": [float(x) for x in rest[i]]}
        if children[i]:
            nd["children"] = children[i]
        nodes.append(nd)
    doc: dict = {"asset": {"version": "2.0", "generator": "animesh"}, "scene": 0}
    scene_nodes = sk.roots()
    group = None
    if len(scene_nodes) > 1:
        # A forest: glTF wants the joints of a skin under one node, so add an identity parent.
        group = len(nodes)
        nodes.append({"name": character.name + "_shapes", "children": scene_nodes})
        scene_nodes = [group]
    skin = character.skin
    if skin is not None and skin.vertex_count:
        pos = np.ascontiguousarray(skin.rest_vertices, dtype=np.float32)
        nrm = np.asarray(skin.rest_normals, dtype=np.float64)
        ln = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.where(ln > 1e-12, nrm / np.where(ln > 1e-12, ln, 1.0), (0.0, 1.0, 0.0)).astype(np.float32)
        joints, weights = _clean_influences(skin.joints, skin.weights)
        if joints.size and int(joints.max()) >= jn:
            raise UserError(f"skin of {character.name!r} uses joint {int(joints.max())}, the skeleton has {jn}")
        attrs = {"POSITION": b.add(pos, FLOAT, "VEC3", ARRAY_BUFFER, bounds=True),
                 "NORMAL": b.add(nrm, FLOAT, "VEC3", ARRAY_BUFFER)}
        if skin.colors is not None:
            attrs["COLOR_0"] = b.add(np.clip(skin.colors, 0, 1).astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER)
        attrs["JOINTS_0"] = b.add(joints, USHORT, "VEC4", ARRAY_BUFFER)
        attrs["WEIGHTS_0"] = b.add(weights, FLOAT, "VEC4", ARRAY_BUFFER)
        prim = {"attributes": attrs, "mode": 4}
        if len(skin.triangles):
            idx = skin.triangles.reshape(-1)
            small = skin.vertex_count <= 65535
            prim["indices"] = b.add(idx.astype(np.uint16 if small else np.uint32), USHORT if small else UINT,
                                    "SCALAR", ELEMENT_ARRAY_BUFFER, bounds=True)
        ib = np.array(skin.inverse_bind, dtype=np.float64)
        if ib.shape != (jn, 4, 4):
            raise UserError(f"skin of {character.name!r} has {len(ib)} inverse bind matrices for {jn} joints")
        ib[:, 3, :] = (0.0, 0.0, 0.0, 1.0)  # exactly affine, as the validator requires
        ibm = b.add(ib.transpose(0, 2, 1).reshape(jn, 16).astype(np.float32), FLOAT, "MAT4")
        doc["meshes"] = [{"name": skin.name or character.name, "primitives": [prim]}]
        skin_doc = {"joints": list(range(jn)), "inverseBindMatrices": ibm, "name": character.name}
        skin_doc["skeleton"] = scene_nodes[0]
        doc["skins"] = [skin_doc]
        scene_nodes = scene_nodes + [len(nodes)]
        nodes.append({"name": (skin.name or character.name) + "_mesh", "mesh": 0, "skin": 0})
    doc["nodes"] = nodes
    doc["scenes"] = [{"name": character.name, "nodes": scene_nodes}]
    if poses is not None and len(poses.times):
        if poses.local_rotations.shape[1] != jn:
            raise UserError(f"poses have {poses.local_rotations.shape[1]} joints, the skeleton has {jn}")
        times = (poses.times - poses.times[0]).astype(np.float32)
        if len(times) > 1 and np.any(np.diff(times) <= 0):
            raise UserError("pose times are too close together for float32 keys")
        t_in = b.add(times, FLOAT, "SCALAR", bounds=True)
        rot = continuous(poses.local_rotations).astype(np.float32)
        tr = poses.local_translations
        moving = np.max(np.abs(tr - sk.offset[None]), axis=0).max(axis=-1) > 1e-9 * max(sk.size(), 1.0)
        samplers, channels = [], []
        for i in range(jn):
            out = b.add(np.ascontiguousarray(rot[:, i]), FLOAT, "VEC4")
            samplers.append({"input": t_in, "output": out, "interpolation": "LINEAR"})
            channels.append({"sampler": len(samplers) - 1, "target": {"node": i, "path": "rotation"}})
            if sk.parent[i] < 0 or moving[i]:
                out = b.add(np.ascontiguousarray(tr[:, i].astype(np.float32)), FLOAT, "VEC3")
                samplers.append({"input": t_in, "output": out, "interpolation": "LINEAR"})
                channels.append({"sampler": len(samplers) - 1, "target": {"node": i, "path": "translation"}})
        doc["animations"] = [{"name": name, "samplers": samplers, "channels": channels}]
    if b.size:
        doc["buffers"] = [{"byteLength": b.size}]
        doc["bufferViews"] = b.views
        doc["accessors"] = b.accessors
    return doc, b.bytes()


def glb_bytes(doc: dict, binary: bytes) -> bytes:
    """A GLB container: 12-byte header, JSON chunk padded with spaces, BIN chunk with zeros."""
    js = json.dumps(doc, separators=(",", ":")).encode("utf-8")
    js += b" " * ((-len(js)) % 4)
    binary += b"\0" * ((-len(binary)) % 4)
    chunks = struct.pack("<II", len(js), 0x4E4F534A) + js
    if binary:
        chunks += struct.pack("<II", len(binary), 0x004E4942) + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def as_poses(character: Character, clip_or_poses) -> SampledPoses | None:
    if clip_or_poses is None or isinstance(clip_or_poses, SampledPoses):
        return clip_or_poses
    if isinstance(clip_or_poses, Clip):
        return poses_from_clip(character, clip_or_poses)
    if isinstance(clip_or_poses, tuple) and len(clip_or_poses) == 3:
        return SampledPoses(*clip_or_poses)
    raise TypeError("expected a Clip, SampledPoses, (times, local_rotations, local_translations) or None")


def export_glb(path: str | Path, character: Character, clip_or_poses=None, fps: float = 30.0,
               name: str = "animesh") -> dict:
    """Write ``character`` animated by ``clip_or_poses`` (a Clip of its skeleton, relative to the
    rest rotations; a SampledPoses or a (times, local_rotations, local_translations) tuple with
    full local rotations; or None for the rest pose) to a GLB, resampled at ``fps``.
    Returns {"path", "bytes", "keys", "joints"}."""
    poses = as_poses(character, clip_or_poses)
    if poses is not None:
        poses = resample(poses, fps)
    doc, binary = glb_document(character, poses, name)
    data = glb_bytes(doc, binary)
    atomic_write(path, lambda fh: fh.write(data))
    return {"path": str(path), "bytes": len(data), "keys": 0 if poses is None else len(poses.times),
            "joints": character.skeleton.joint_count}


def export_bvh(path: str | Path, character: Character, clip_or_poses, fps: float = 30.0,
               channel_order: str = "ZXY") -> dict:
    """Write the skeleton's motion as BVH (``devices.bvh.write_bvh``): rotation channels in
    ``channel_order`` (intrinsic, e.g. ZXY means R = Rz·Rx·Ry) on every joint, position channels
    on the roots. The BVH rest pose has identity rotations, so the full local rotations are
    written and the offsets are the skeleton's."""
    poses = as_poses(character, clip_or_poses)
    if poses is None:
        sk = character.skeleton
        poses = SampledPoses(np.zeros(1), quat.multiply(sk.rest_rotation, character.modeling)[None], sk.offset[None])
    poses = resample(poses, fps, keep_end=False)  # BVH frames are evenly spaced
    sk = character.skeleton
    roots = tuple(sk.names[r] for r in sk.roots())
    rot, tr = continuous(poses.local_rotations), poses.local_translations
    if len(roots) > 1:
        sk, rot, tr = _one_root(character.name, sk, rot, tr)
    write_bvh(path, sk, poses.times - poses.times[0], rot, tr, channel_order=channel_order,
              position_joints=roots + (sk.names[0],) if len(roots) > 1 else roots)
    return {"path": str(path), "keys": len(poses.times), "joints": character.skeleton.joint_count}


def _one_root(name: str, sk, rot: np.ndarray, tr: np.ndarray):
    """A skeleton of several shapes under one added root joint ``{name}_shapes`` at the origin
    that never moves: BVH readers (bvhio, Blender's) take one ROOT per file. The shapes' roots
    keep their position channels. Returns (skeleton, rotations, translations) with the new
    joint first."""
    names = list(sk.names)
    top = f"{name}_shapes"
    while top in names:
        top += "_"
    parent = np.concatenate([[-1], np.where(sk.parent >= 0, sk.parent + 1, 0)])
    offset = np.concatenate([np.zeros((1, 3)), sk.offset])
    rest = np.concatenate([quat.identity(1), sk.rest_rotation])
    f = rot.shape[0]
    rot = np.concatenate([np.broadcast_to(quat.identity(1), (f, 1, 4)), rot], axis=1)
    tr = np.concatenate([np.zeros((f, 1, 3)), tr], axis=1)
    return Skeleton([top] + names, parent, offset, rest), rot, tr
