"""Joint-by-joint retargeting: a stream whose joints have the target's names (a Mixamo animation
onto a Mixamo character, with or without the ``mixamorig:`` prefix; a BVH onto its own skeleton)
drives every joint of the target that has a namesake, with no chains to give.

The rotation is transferred relative to each rest pose, in world axes. For source joint s let
``D_s(t) = G_s(t) · G_s(rest)^-1`` be its world rotation away from its rest orientation (the
rest pose of a rotation stream is its zero-rotation pose: a BVH's OFFSETs, a glTF's node TRS).
Target joint j, whose nearest driven ancestor is a (with source namesake a'), gets the local
animation rotation

    A_j = G_j(rest)^-1 · D_a'(t)^-1 · D_s(t) · G_j(rest)

so that its world rotation is ``D_s(t) · G_j(rest)``: each target joint turns, in world axes,
the way its namesake turns away from the stream's rest pose, starting from the target's own
rest pose. Two skeletons with the same rest pose then move alike; when the rest poses differ
(a target in an A-pose driven by a T-pose stream) the target keeps its difference: its arms stay
as far below the stream's as they are at rest. When the stream's rest is far from the character's bind pose
(its skin's inverse bind matrices) and the two are one rig, the bind pose is the stream's rest
(:func:`bind_pose_rest`); when they are not one rig, :func:`rest_pose_warning` says so in one
line. Root translation is ``systems.retarget.root_motion``'s.

Each driven joint is one two-joint chain binding (the joint and one of its children) with a
two-node track ``[I, D_a'^-1 · D_s]`` and an identity basis, so edits, takes, the project file
and export treat it like any chain. Joints without children (end bones) are not driven: their
rotation moves nothing but what is weighted to them.
"""
from __future__ import annotations

import re

import numpy as np

from animesh.components import quat
from animesh.components.binding import ChainBinding
from animesh.components.motion import Clip, MotionTrack
from animesh.components.skeleton import NAME_SEPARATORS
from animesh.systems.fk import forward_kinematics

MIN_JOINTS = 3  # fewer namesakes than this is a coincidence ("Hips"), not the same rig
_PREFIX = re.compile(r"^(mixamorig\d*[_:]?)", re.IGNORECASE)




def canonical_name(name: str) -> str:
    """A joint name without its namespace (``mixamorig:LeftArm`` → ``leftarm``): everything up to
    the last ``:``, a leading ``mixamorig`` (``mixamorig_``, ``mixamorig1:``), case; runs of
    :data:`NAME_SEPARATORS` read as one ``_`` (``PB L Hand`` and ``PB_L_Hand``, as a BVH file
    writes it: ``devices.bvh.bvh_names``, are one name)."""
    n = str(name).rsplit(":", 1)[-1]
    n = _PREFIX.sub("", n) or n
    return NAME_SEPARATORS.sub("_", n).lower()


def joint_map(source_skeleton, target_skeleton, min_joints: int = MIN_JOINTS) -> list[tuple[str, str]]:
    """(source name, target name) of every target joint with exactly one namesake in the source
    (names compared by :func:`canonical_name`), in target joint order; [] when fewer than
    ``min_joints`` of the target's joints that have children find one."""
    by_name: dict[str, list[str]] = {}
    for n in source_skeleton.names:
        by_name.setdefault(canonical_name(n), []).append(n)
    seen: dict[str, int] = {}
    for n in target_skeleton.names:
        seen[canonical_name(n)] = seen.get(canonical_name(n), 0) + 1
    pairs = []
    for n in target_skeleton.names:
        c = canonical_name(n)
        if seen[c] == 1 and len(by_name.get(c, ())) == 1:
            pairs.append((by_name[c][0], n))
    inner = sum(1 for _, t in pairs if target_skeleton.children(target_skeleton.index(t)))
    return pairs if inner >= min_joints else []


def is_joint_pair(pair) -> bool:
    """Whether a (source, target) binding pair names single joints (joint-by-joint)."""
    src, tgt = pair
    return len(src) == 1 and len(tgt) == 1


def rest_deltas(clip: Clip, rest=None) -> np.ndarray:
    """(F, J, 4) world rotations of every source joint away from its rest orientation (``rest``
    (J, 4) world rotations; None: the stream's own zero-rotation pose)."""
    if clip.world_positions is not None:
        raise ValueError("joint-by-joint transfer needs a stream with rotations; a positions stream "
                         "(Kinect, Leap) is bound by chains (--bind)")
    sk = clip.skeleton
    _, wr = forward_kinematics(sk, None, clip.local_rotations, clip.local_translations)
    if rest is None:
        _, rest = forward_kinematics(sk)
    return quat.normalize(quat.multiply(wr, quat.conjugate(rest)[None]))


REST_WARN_DEGREES = 10.0


def bind_rotations(character) -> np.ndarray | None:
    """(J, 4) world rotations of the character's bind pose, from its skin's inverse bind
    matrices (scale taken out), or None without a skin."""
    skin = getattr(character, "skin", None)
    if skin is None:
        return None
    world = np.linalg.inv(np.asarray(skin.inverse_bind, np.float64))[:, :3, :3]
    if len(world) != character.skeleton.joint_count:
        return None
    scale = np.linalg.norm(world, axis=1, keepdims=True)
    return quat.from_matrix(world / np.where(scale > 0, scale, 1.0))


def bind_pose_rest(character, clip: Clip, pairs) -> np.ndarray | None:
    """(J, 4) world rest rotations of the stream's joints with the character's bind pose as
    their rest, when the two are one rig (every namesake's offset agrees, to 1e-4 of the
    skeleton's size) and the character has a bind pose; else None. Each namesake joint whose
    parent is one too rests at the bind pose's local rotation; the others keep the stream's."""
    bind_rot = bind_rotations(character)
    if bind_rot is None:
        return None
    tgt, src = character.skeleton, clip.skeleton
    size = max(float(np.abs(tgt.offset).max()), 1e-12)
    rest = src.rest_rotation.copy()
    for s, t in pairs:
        i, j = src.index(s[0]), tgt.index(t[0])
        if np.abs(src.offset[i] - tgt.offset[j]).max() > 1e-4 * size:
            return None
        a = tgt.parent[j]
        if a >= 0 and src.parent[i] >= 0:
            rest[i] = quat.multiply(quat.conjugate(bind_rot[a]), bind_rot[j])
    sk = src.copy()
    sk.rest_rotation = quat.normalize(rest)
    return forward_kinematics(sk)[1]


def rest_pose_warning(character, clip: Clip, pairs) -> str | None:
    """One line when the stream's rest pose (its zero-rotation pose: a BVH's OFFSETs, a glTF
    animation's node TRS) is far from the character's bind pose (its skin's inverse bind
    matrices) at a namesake joint: the stream's nodes may rest in a frame of its motion, and
    joint-by-joint driving, which turns each joint away from the stream's rest, is then off by
    that much. None when they agree within REST_WARN_DEGREES, or there is no bind pose."""
    bind_rot = bind_rotations(character)
    if bind_rot is None or clip.world_positions is not None:
        return None
    tgt, src = character.skeleton, clip.skeleton
    _, src_rest = forward_kinematics(src)
    worst, where = 0.0, ""
    for s, t in pairs:
        i, j = src.index(s[0]), tgt.index(t[0])
        a, b = tgt.parent[j], src.parent[i]
        if a < 0 or b < 0:
            continue
        # Compare local rotations (a constant armature transform above both cancels).
        lt = quat.multiply(quat.conjugate(bind_rot[a]), bind_rot[j])
        ls = quat.multiply(quat.conjugate(src_rest[b]), src_rest[i])
        ang = float(np.degrees(2 * np.arccos(min(1.0, abs(float(np.dot(lt, ls)))))))
        if ang > worst:
            worst, where = ang, t[0]
    if worst <= REST_WARN_DEGREES:
        return None
    return (f"the stream's rest pose is {worst:.1f}° from {character.name!r}'s bind pose at {where!r}: its "
            f"nodes may rest in a frame of the motion, and joint-by-joint driving is off by as much")


def bind_joint_pairs(character, clip: Clip, pairs, layer: int = 0) -> list[ChainBinding]:
    """Bind each ([source joint], [target joint]) of ``pairs`` joint by joint (module doc): a track per
    driven target joint added to ``character.tracks``, a chain binding per track added to
    ``character.chains`` (rows rebuilt by the caller). Returns the new ChainBindings."""
    src, tgt = clip.skeleton, character.skeleton
    mapping = {tgt.index(t[0]): src.index(s[0]) for s, t in pairs}
    warning = rest_pose_warning(character, clip, pairs)
    rest = bind_pose_rest(character, clip, pairs) if warning else None
    delta = rest_deltas(clip, rest)
    if rest is not None:
        note = ("the stream's rest pose is not the character's bind pose: each joint is turned "
                "relative to the bind pose (names and offsets agree)")
        character.meta = dict(character.meta, _notes=list(character.meta.get("_notes", [])) + [note])
    elif warning:
        character.meta = dict(character.meta, warnings=list(character.meta.get("warnings", [])) + [warning])
    _, g_rest = forward_kinematics(tgt, character.modeling)
    driven = {j for j in mapping if tgt.children(j)}
    times = clip.times - clip.times[0]
    cid = max([c.chain_id for c in character.chains], default=-1) + 1
    out = []
    for j in sorted(driven):
        a = int(tgt.parent[j])
        while a >= 0 and a not in driven:
            a = int(tgt.parent[a])
        s = mapping[j]
        rel = delta[:, s] if a < 0 else quat.multiply(quat.conjugate(delta[:, mapping[a]]), delta[:, s])
        rot = np.empty((len(times), 2, 4))
        rot[:, 0] = quat.IDENTITY
        rot[:, 1] = quat.hemisphere_continuous(quat.normalize(rel), axis=0)
        names = [src.names[mapping[a]] if a >= 0 else src.names[s], src.names[s]]
        character.tracks.append(MotionTrack(times=times, params=np.array([0.0, 1.0]), basis=np.eye(3), rotations=rot,
                                            source_joints=names, name=f"{clip.name}:{src.names[s]}"))
        child = tgt.children(j)[0]
        chain = ChainBinding(chain_id=cid, track=len(character.tracks) - 1,
                             target_joints=[tgt.names[j], tgt.names[child]], params=np.array([0.0, 1.0]),
                             basis=np.eye(3), frames=g_rest[j][None].copy(), layer=int(layer), source_joints=names)
        character.chains.append(chain)
        out.append(chain)
        cid += 1
    return out
