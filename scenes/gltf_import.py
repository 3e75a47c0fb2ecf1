"""glTF 2.0 import (``.gltf`` with external or embedded buffers, ``.glb``) of skinned characters.

The container and accessors are decoded in :mod:`scenes.gltf_file`, the skeleton and skins are
built in :mod:`scenes.gltf_skin`; every problem in a file is one FormatError line. Animations become
:class:`components.motion.Clip` objects relative to the rest rotations.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from animesh.components import quat
from animesh.components.character import Character
from animesh.components.motion import Clip
from animesh.components.skin import Skin
from animesh.engine.errors import FormatError, UserError
from animesh.engine.limits import MAX_ANIMATION_SECONDS, MAX_POSES
from animesh.scenes.gltf_anim import animation_joint_nodes, non_joint_targets, unusable_reason
from animesh.scenes.gltf_file import GltfFile
from animesh.scenes.gltf_skin import build_skeleton, build_skins
from animesh.scenes.static_mesh import gltf_static_character

MAX_KEYS_PER_SECOND = 60.0


@dataclass
class GltfAsset:
    """What a glTF file holds, in the engine's terms.

    character : skeleton (joints in depth-first order) and combined skin (or None);
    skins : one Skin per skinned mesh node (and per mesh rigidly attached to a joint), in the
        skeleton's joint indexing; clips : animation name → Clip of ``character.skeleton``;
    counts : vertices, triangles, joints (distinct skin joints), nodes (skeleton joints);
    node_of_joint : (J,) glTF node index of each skeleton joint."""

    character: Character
    skins: list[Skin]
    clips: dict[str, Clip]
    warnings: list[str]
    counts: dict[str, int]
    node_of_joint: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))












# --------------------------------------------------------------------------- animation

def _sample(times: np.ndarray, key_t: np.ndarray, vals: np.ndarray, interp: str, is_rot: bool) -> np.ndarray:
    """Values (len(times), C) of a glTF sampler at ``times`` (clamped outside its keys)."""
    n = len(key_t)
    if interp == "CUBICSPLINE":
        vals = vals.reshape(n, 3, -1)
        a_in, v, b_out = vals[:, 0], vals[:, 1], vals[:, 2]
    else:
        v = vals
    if n == 1:
        return np.repeat(v[:1], len(times), axis=0)
    k = np.clip(np.searchsorted(key_t, times, side="right") - 1, 0, n - 2)
    t0, t1 = key_t[k], key_t[k + 1]
    dt = np.maximum(t1 - t0, 1e-12)
    u = np.clip((times - t0) / dt, 0.0, 1.0)
    if interp == "STEP":
        out = np.where((u >= 1.0)[:, None], v[k + 1], v[k])
    elif interp == "CUBICSPLINE":
        u2, u3 = u * u, u * u * u
        h00, h10 = 2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u
        h01, h11 = -2 * u3 + 3 * u2, u3 - u2
        d = dt[:, None]
        out = h00[:, None] * v[k] + h10[:, None] * d * b_out[k] + h01[:, None] * v[k + 1] + h11[:, None] * d * a_in[k + 1]
    elif is_rot:
        out = quat.slerp(v[k], v[k + 1], u)
    else:
        out = v[k] + u[:, None] * (v[k + 1] - v[k])
    return quat.normalize(out) if is_rot else out


def _animation_clip(g, ai, anim, skel, node_of_joint, joint_of_node, ws, world, parent, trs, warnings) -> Clip:
    name = str(anim.get("name") or f"animation{ai}")
    samplers = anim.get("samplers", [])
    chans = []
    all_keys, smooth = [], False
    for ci, ch in enumerate(anim.get("channels", [])):
        tgt = ch.get("target", {})
        path = tgt.get("path")
        s = samplers[_idx(g, samplers, ch.get("sampler"), f"animation {ai} channel {ci} sampler")]
        if "node" not in tgt:
            continue
        g.ref("nodes", tgt["node"], f"animation {ai} channel {ci} target")
        interp = s.get("interpolation", "LINEAR")
        if interp not in ("LINEAR", "STEP", "CUBICSPLINE"):
            raise g.fail(f"animation {ai} sampler: unknown interpolation {interp!r}")
        key_t = g.accessor(s.get("input"), f"animation {ai} sampler input")[:, 0]
        if not np.all(np.isfinite(key_t)) or np.max(np.abs(key_t), initial=0.0) > MAX_ANIMATION_SECONDS:
            raise g.fail(f"animation {ai} ({name}): a key time is not finite or beyond "
                         f"{MAX_ANIMATION_SECONDS:g} s, the limit of an animation")
        if len(key_t) == 0 or np.any(np.diff(key_t) <= 0):
            raise g.fail(f"animation {ai} ({name}): sampler input times must increase strictly")
        vals = g.accessor(s.get("output"), f"animation {ai} sampler output").astype(np.float64)
        if not np.all(np.isfinite(vals)):
            raise g.fail(f"animation {ai} ({name}) channel {ci}: a key value is not finite")
        per = 3 if interp == "CUBICSPLINE" else 1
        if path in ("rotation", "translation", "scale") and len(vals) != per * len(key_t):
            raise g.fail(f"animation {ai} ({name}) channel {ci}: {len(vals)} outputs for {len(key_t)} keys")
        j = joint_of_node[tgt["node"]]
        if path == "weights":
            continue
        if j < 0:
            warnings.append(f"animation {name!r}: node {tgt['node']} is not part of the skeleton; its {path} channel is ignored")
            continue
        if path == "scale":
            rest_s = trs[tgt["node"]][2]
            if np.max(np.abs(vals[per - 1::per] - rest_s)) > 1e-4 * max(np.max(np.abs(rest_s)), 1.0):
                warnings.append(f"animation {name!r}: scale of node {tgt['node']} is animated; ignored")
            continue
        all_keys.append(key_t)
        smooth |= interp != "LINEAR"
        chans.append((j, path, key_t, vals, interp))
    if not all_keys:
        times = np.zeros(1)
    else:
        keys = np.unique(np.concatenate(all_keys))
        span = keys[-1] - keys[0]
        if smooth or len(keys) > span * MAX_KEYS_PER_SECOND + 2:
            # Curves between keys matter: sample uniformly (keys kept so nothing is cut off).
            n = int(np.ceil(span * MAX_KEYS_PER_SECOND)) + 1
            keys = np.unique(np.concatenate([keys, np.linspace(keys[0], keys[-1], max(n, 2))]))
            keys = keys[np.concatenate([[True], np.diff(keys) > 1e-6])]
        times = keys
    f, jn = len(times), skel.joint_count
    if f * jn > MAX_POSES:
        raise g.fail(f"animation {ai} ({name}): {f} keys × {jn} joints is over the limit of {MAX_POSES} poses")
    rel = quat.identity((f, jn))
    trans = np.broadcast_to(skel.offset, (f, jn, 3)).copy()
    rest_local = np.array([trs[n][1] for n in node_of_joint]).reshape(-1, 4)
    for j, path, key_t, vals, interp in chans:
        v = _sample(times, key_t, vals, interp, path == "rotation")
        nd = node_of_joint[j]
        p = parent[nd]
        if path == "rotation":
            rel[:, j] = quat.multiply(quat.conjugate(rest_local[j]), v)
        elif skel.parent[j] >= 0:
            trans[:, j] = ws[p] * v
        elif p >= 0:
            trans[:, j] = world[1][p] + ws[p] * quat.rotate(world[0][p], v)
        else:
            trans[:, j] = v
    rel = quat.hemisphere_continuous(rel, axis=0)
    return Clip(skel, times - times[0], rel, trans, name=name,
                meta={"time_offset": float(times[0]), "source": g.where, "moved_joints": len({c[0] for c in chans})})


def _idx(g, lst, i, where) -> int:
    if not isinstance(i, int) or not 0 <= i < len(lst):
        raise g.fail(f"{where} index {i} out of range (there are {len(lst)})")
    return i


# --------------------------------------------------------------------------- public API

def load_gltf(path: str | Path, animation: str | None = None) -> GltfAsset:
    """Read a skinned glTF / GLB. ``animation``: sample only that animation (UserError when the
    file has none by that name). A file without skins becomes a single-joint static character."""
    return _load(GltfFile(path), animation)


def _load(g: GltfFile, animation: str | None) -> GltfAsset:
    warnings: list[str] = []
    reason = unusable_reason(g)
    if reason is not None:
        raise g.fail(reason)
    joint_nodes = animation_joint_nodes(g)  # an animation-only file: its animated nodes are the joints
    if not g.items("skins") and joint_nodes is None:
        ch = gltf_static_character(g, warnings)
        counts = {"vertices": ch.skin.vertex_count if ch.skin else 0,
                  "triangles": len(ch.skin.triangles) if ch.skin else 0, "joints": 0, "nodes": 1}
        ch.meta["warnings"] = warnings
        return GltfAsset(ch, [ch.skin] if ch.skin else [], {}, warnings, counts, np.zeros(1, dtype=np.int64))
    skel, node_of_joint, joint_of_node, ws, world, parent, trs = build_skeleton(g, warnings, joint_nodes)
    skins, combined = build_skins(g, skel, node_of_joint, joint_of_node, ws, world, parent, warnings)
    clips: dict[str, Clip] = {}
    anims = g.items("animations")
    names = [str(a.get("name") or f"animation{i}") for i, a in enumerate(anims)]
    if animation is not None and animation not in names:
        raise UserError(f"{g.where} has no animation {animation!r} (it has: {', '.join(names) or 'none'})")
    for ai, a in enumerate(anims):
        if animation is not None and names[ai] != animation:
            continue
        clip = _animation_clip(g, ai, a, skel, node_of_joint, joint_of_node, ws, world, parent, trs, warnings)
        clip.meta["non_joint_nodes"] = non_joint_targets(a, joint_of_node)
        key = clip.name if clip.name not in clips else f"{clip.name}_{ai}"
        clips[key] = clip
    ch = Character(name=g.path.stem, skeleton=skel, skin=combined)
    ch.meta.update({"source": str(g.path), "clips": clips, "warnings": warnings})
    if joint_nodes is not None:
        ch.meta["animation_only"] = True
    n_joints = len({j for sk in g.items("skins") for j in sk.get("joints", [])})
    counts = {"vertices": combined.vertex_count if combined else 0,
              "triangles": len(combined.triangles) if combined else 0,
              "joints": n_joints, "nodes": skel.joint_count}
    return GltfAsset(ch, skins, clips, warnings, counts, node_of_joint)


def inspect_gltf(path: str | Path) -> dict:
    """What ``animesh inspect FILE.glb --json`` reports, as plain JSON types.

    kind : "character" (skinned), "animation" (no skin and no mesh: skeleton nodes and
    animations, see :mod:`scenes.gltf_anim`) or "shape" (no skin: a static mesh); joints :
    names of the distinct skin joints (of an animation, its skeleton's), in skeleton order; skeleton_joints / skeleton_parents : every joint of
    the imported skeleton (skin joints plus the nodes between them: the names ``--bind``
    accepts) and its parent index (-1 for a root); skins : {"count", "joint_counts" (per skin),
    "names"}; vertices / triangles : of all meshes together; animations : [{"name" (what
    ``FILE.glb#name`` selects), "duration" (s), "keys"}]; warnings : what the import adjusted."""
    g = GltfFile(path)
    a = _load(g, None)
    sk = a.character.skeleton
    skins = g.items("skins")
    skin_nodes = {j for s in skins for j in s.get("joints", [])}
    joints = [sk.names[k] for k, n in enumerate(a.node_of_joint) if skins and int(n) in skin_nodes]
    if a.character.meta.get("animation_only"):
        joints = list(sk.names)
    kind = "character" if skins else ("animation" if a.character.meta.get("animation_only") else "shape")
    return {"kind": kind, "file": g.where,
            "joints": joints, "skeleton_joints": list(sk.names), "skeleton_parents": [int(p) for p in sk.parent],
            "skins": {"count": len(skins), "joint_counts": [len(s.get("joints", [])) for s in skins],
                      "names": [str(s.get("name") or f"skin{i}") for i, s in enumerate(skins)]},
            "vertices": int(a.counts["vertices"]), "triangles": int(a.counts["triangles"]),
            "animations": [{"name": k, "duration": round(c.duration, 6), "keys": int(c.frame_count)}
                           for k, c in a.clips.items()],
            "warnings": list(a.warnings)}


def split_spec(spec: str) -> tuple[str, str | None]:
    """``"Fox.glb#Walk"`` → ("Fox.glb", "Walk"); without ``#`` the name is None."""
    path, _, name = str(spec).partition("#")
    return path, (name or None)


def load_gltf_clip(spec: str) -> Clip:
    """The clip ``FILE.glb#Name`` (without ``#Name``: the file's first animation)."""
    path, name = split_spec(spec)
    asset = load_gltf(path, animation=name)
    if not asset.clips:
        what = "static mesh" if asset.character.meta.get("static") else "character"
        raise UserError(f"{Path(path).name} has no animations (a {what}: usable as a target, not as a stream)")
    clip = next(iter(asset.clips.values()))
    if clip.meta.get("moved_joints", 1) == 0:
        nodes = clip.meta.get("non_joint_nodes") or []
        what = (f"targets node{'s' if len(nodes) != 1 else ''} {', '.join(map(str, nodes))} that "
                f"{'are' if len(nodes) != 1 else 'is'} not {'joints' if len(nodes) != 1 else 'a joint'}"
                if nodes else "moves no joint")
        raise FormatError(f"{Path(path).name}: animation {clip.name!r} {what}: it drives nothing")
    clip.warnings.extend(asset.warnings)
    return clip


def load_gltf_character(spec: str) -> Character:
    """The character of ``FILE.glb`` (``#Name`` ignored here; its clips are in ``meta['clips']``)."""
    return load_gltf(split_spec(spec)[0]).character
