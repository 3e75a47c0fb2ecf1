"""Symmetric parts (the paper's future work: "if rotational symmetry is detected, the animator
would only need to specify the mapping to one tentacle"): the target chains that repeat a bound
one around the character's vertical axis, and their bindings to the bound chain's motion.

A chain C' is a copy of the bound chain C when

- it has C's topology: as many joints, each with as many children as C's joint at that place;
- each of its bones is as long as C's within ``tolerance`` × C's length;
- a rotation about the vertical axis through the skeleton's root, or a reflection across a
  vertical plane through that axis, maps C's root joint onto C''s root joint (within the same
  tolerance) and C's heading (its horizontal direction from its root to its centroid) onto
  C''s heading within ``HEADING_DEGREES``. The rest of the rest shape may differ (the squid's
  front arms hang steeper than its back ones): the copy turns by the same rotations from its
  own rest.

The copy is bound to the bound chain's track with the chain basis mapped by that relation
(``R · B`` for a rotation R; for a reflection M the half-turn ``H = -M`` about its plane's
normal, as conjugating by M or by H is the same map on rotations), so its bones turn by
``R W R^-1`` where the bound ones turn by W: the bound motion expressed in the copy's frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from animesh.systems.fk import forward_kinematics
from animesh.systems.retarget.chains import DEFAULT_UP, bind_chain

TOLERANCE = 0.05
HEADING_DEGREES = 30.0
KINDS = ("auto", "rotation", "mirror")


@dataclass(frozen=True)
class Copy:
    """A chain symmetric to a bound one: ``joints`` (names root→tip); ``relation`` "rotation" or
    "mirror"; ``map`` (3, 3) float64 the linear map of world vectors (det +1 or -1);
    ``basis_rotation`` (3, 3) the proper rotation applied to the chain basis; ``angle``
    (radians, 0..2π) the copy's place around the axis counter-clockwise seen from above;
    ``error`` the mapped rest joints' largest distance to the copy's, over the chain length."""

    joints: tuple[str, ...]
    relation: str
    map: np.ndarray
    basis_rotation: np.ndarray
    angle: float
    error: float


def rotation_about(axis, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` radians about the unit ``axis`` (right-handed)."""
    a = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def reflection_across(normal) -> np.ndarray:
    """(3, 3) reflection across the plane through the origin with the given normal."""
    n = np.asarray(normal, np.float64) / np.linalg.norm(normal)
    return np.eye(3) - 2.0 * np.outer(n, n)


def _paths(skeleton, start: int, children, length: int):
    """Every parent→child path of ``length`` joints from ``start`` (lists of indices)."""
    out, stack = [], [[start]]
    while stack:
        p = stack.pop()
        if len(p) == length:
            out.append(p)
            continue
        stack.extend(p + [c] for c in children[p[-1]])
    return out


def _subtree_points(positions, children, idx) -> np.ndarray:
    """The rest positions of a chain's joints and everything that hangs from them."""
    seen, stack = set(), list(idx)
    while stack:
        j = stack.pop()
        if j not in seen:
            seen.add(j)
            stack.extend(children[j])
    return positions[sorted(seen)]


def _azimuth(v, up, ref) -> float:
    """Angle (0..2π) of v's horizontal part from ``ref`` counter-clockwise about ``up``."""
    h = v - np.dot(v, up) * up
    return float(np.arctan2(np.dot(np.cross(ref, h), up), np.dot(ref, h)) % (2 * np.pi))


def symmetric_copies(character, chain_names, tolerance: float = TOLERANCE, kind: str = "auto",
                     up=DEFAULT_UP, exclude=()) -> list[Copy]:
    """The chains of ``character`` symmetric to ``chain_names`` (root→tip), ordered by their
    angle around the axis from the bound chain. ``kind``: rotation, mirror, or auto (per copy
    the relation whose mapped chain and sub-tree lie nearer the copy's; a tie is a rotation).
    Chains sharing a joint with the bound chain, with ``exclude`` (joint names) or with an
    earlier copy are not taken."""
    if kind not in KINDS:
        raise ValueError(f"symmetry kind {kind!r}: one of {', '.join(KINDS)}")
    sk = character.skeleton
    idx = sk.chain(list(chain_names))
    pos = forward_kinematics(sk, character.modeling)[0]
    up = np.asarray(up, np.float64) / np.linalg.norm(up)
    root = int(np.flatnonzero(np.asarray(sk.parent) < 0)[0])
    centre = pos[root]
    children = [[] for _ in range(sk.joint_count)]
    for j, p in enumerate(sk.parent):
        if p >= 0:
            children[int(p)].append(j)
    branching = [len(children[j]) for j in idx[:-1]]
    rest = pos[idx] - centre
    bones = np.linalg.norm(np.diff(rest, axis=0), axis=1)
    length = float(bones.sum())
    if length <= 0:
        return []
    tol = tolerance * length
    radial = rest[0] - np.dot(rest[0], up) * up
    if np.linalg.norm(radial) < tol:
        return []  # a chain on the axis has no place around it
    ref = radial / np.linalg.norm(radial)
    heading = rest.mean(axis=0) - rest[0]
    sub = _subtree_points(pos, children, idx) - centre
    taken = set(int(i) for i in idx) | {sk.index(n) for n in exclude}
    found: list[Copy] = []
    for start in range(sk.joint_count):
        for path in _paths(sk, start, children, len(idx)):
            if taken & set(path) or [len(children[j]) for j in path[:-1]] != branching:
                continue
            other = pos[path] - centre
            if np.abs(np.linalg.norm(np.diff(other, axis=0), axis=1) - bones).max() > tol:
                continue
            angle = _azimuth(other[0], up, ref)
            rot = rotation_about(up, angle)
            # The vertical plane through the axis halfway between the two roots.
            mirror = reflection_across(np.cross(up, rotation_about(up, angle / 2.0) @ ref))
            fits = []
            for relation, m in (("rotation", rot), ("mirror", mirror)):
                if kind not in ("auto", relation) or np.linalg.norm(m @ rest[0] - other[0]) > tol:
                    continue
                h_map, h_copy = m @ heading, other.mean(axis=0) - other[0]
                flat = [v - np.dot(v, up) * up for v in (h_map, h_copy)]
                if min(np.linalg.norm(f) for f in flat) > 1e-9 * length:
                    cos = np.dot(*flat) / (np.linalg.norm(flat[0]) * np.linalg.norm(flat[1]))
                    if cos < np.cos(np.radians(HEADING_DEGREES)):
                        continue
                mapped = sub @ m.T
                near = np.linalg.norm(mapped[:, None] - (_subtree_points(pos, children, path) - centre)[None], axis=2)
                fits.append((float(near.min(axis=1).max()) / length, relation, m))
            if not fits:
                continue
            spread, relation, m = min(fits, key=lambda f: (round(f[0], 6), f[1] != "rotation"))
            basis_rot = m if relation == "rotation" else -m
            error = float(np.linalg.norm(rest @ m.T - other, axis=1).max()) / length
            found.append(Copy(tuple(sk.names[j] for j in path), relation, m, basis_rot, angle, error))
            taken |= set(path)
    return sorted(found, key=lambda c: c.angle)


def bind_symmetric(character, chain, phase: float = 0.0, kind: str = "auto", tolerance: float = TOLERANCE,
                   exclude=()) -> list:
    """Bind every copy of the bound ChainBinding ``chain`` (:func:`symmetric_copies`) to its
    track, with its basis mapped and copy k (1-based, by angle) ``k × phase`` seconds later in
    the motion. Returns the new ChainBindings."""
    out = []
    copies = symmetric_copies(character, chain.target_joints, tolerance, kind, exclude=exclude)
    for k, c in enumerate(copies, start=1):
        out.append(bind_chain(character, list(c.joints), chain.track, params=chain.params,
                              time_offset=chain.time_offset - k * float(phase), layer=chain.layer,
                              basis=c.basis_rotation @ chain.basis))
    return out
