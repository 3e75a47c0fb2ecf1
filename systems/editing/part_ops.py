"""Edit operations of modeling from scratch, registered in :data:`systems.editing.log.OPS` next
to cut, merge and copy, so ``animesh edit`` ops files, session scripts and the studio run the
same code:

- ``sketch {points, view, depth?, onto?, name?, time?, mirror?, color?, thickness?}``: a part
  from a stroke (:func:`systems.modeling.part.sketch_part`); ``thickness`` (0.2–2, default 1)
  scales it front to back from round. On an empty character it is the first part. A part
  drawn wholly inside the shape it goes onto is refused. ``depth: "surface"`` draws onto the
  character: the drawing plane goes through the surface seen under the part's root (the
  character as posed at ``time``), and ``onto`` defaults to the nearest joint. Without ``onto`` it is a new shape; with it, the
  part is merged onto that joint by the motion-preserving :class:`Merge` as the character is
  posed at ``time`` (default 0): it appears where it was drawn and moves with ``onto`` from then
  on. ``onto: "nearest"`` picks the joint nearest the region the stroke encloses. ``mirror``
  (true, or the twin's name) adds its mirror image across the character's
  symmetry plane, merged onto the joint facing ``onto`` across it; a character without a
  symmetry plane refuses it.
- ``mirror {part, as?}``: the mirror image of a shape (joints ``{as}{name}``, default
  ``mirror_``) as a new shape, across the symmetry plane of the rest of the character.
- ``transform {part, scale?, rotate?, move?}``: scale a shape about its root, turn it about
  its root (``rotate``: degrees about world x, y, z, applied in that order) and move it (metres).

Joints of a sketched part are ``{name}_0`` … (``name`` default ``part``, made unique with ``_2``,
``_3`` … when taken); a part merged onto a joint has one more, ``{name}_root``, at that joint,
from which the part hangs. Its twin is named ``{name}_mirror`` unless ``mirror`` names it.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from animesh.components import quat
from animesh.components.character import Character
from animesh.components.skeleton import Skeleton
from animesh.components.skin import Skin
from animesh.systems.editing import mesh as mesh_edit
from animesh.systems.editing.base import (
    EditError,
    Op,
    bind_world,
    check_number,
    joint,
    pose_now,
    rebuild,
    skeleton_arrays,
    subtree_mask,
)
from animesh.systems.editing.skeleton_ops import Merge
from animesh.systems.modeling.part import THICKNESS, sketch_part, view_frame
from animesh.systems.modeling.stroke import as_points
from animesh.systems.modeling.symmetry import Plane, choose_plane, mesh_spacing, symmetry_planes
from animesh.systems.skinning import skin_vertices

OTHER_COLOR = (0.8, 0.8, 0.8)   # for a character whose skin had no colours, beside a coloured part
NEAREST = "nearest"             # onto: the joint nearest the stroke
SURFACE = "surface"             # depth: on the character's surface under the stroke
INSIDE_SHARE = 1e-3             # a part adding less than this share of its volume lies inside
SEAM_GREY = 0.8                 # the colour systems.editing.mesh.union_skins gives new seam vertices


@dataclass
class Shape:
    """A free-standing rigged piece in bind space, ready to join a character. names J str;
    parent (J,) int64 (-1 root, parents first); position (J, 3) float64 joint positions (rest
    rotations identity); vertices, normals (V, 3) float64; triangles (T, 3) int64; joints (V, 4)
    int64 local joint indices; weights (V, 4) float32; colors (V, 3) float32 or None."""

    names: list
    parent: np.ndarray
    position: np.ndarray
    vertices: np.ndarray
    normals: np.ndarray
    triangles: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    colors: np.ndarray | None = None

    @classmethod
    def of_part(cls, part: Character) -> "Shape":
        sk, s = part.skeleton, part.skin
        pos, _ = sk.rest_world()
        return cls(list(sk.names), sk.parent.astype(np.int64), pos, s.rest_vertices.astype(np.float64),
                   s.rest_normals.astype(np.float64), s.triangles.astype(np.int64), s.joints.astype(np.int64),
                   s.weights, s.colors)

    def transformed(self, m) -> "Shape":
        m = np.asarray(m, np.float64)
        return replace(self, position=self.position @ m[:3, :3].T + m[:3, 3],
                       vertices=self.vertices @ m[:3, :3].T + m[:3, 3], normals=self.normals @ m[:3, :3].T)

    def with_root(self, name: str, position) -> "Shape":
        """The shape hanging from a new root joint ``name`` at ``position``."""
        parent = np.concatenate([[-1], np.where(self.parent < 0, 0, self.parent + 1)])
        return replace(self, names=[name] + list(self.names), parent=parent,
                       position=np.concatenate([np.asarray(position, np.float64).reshape(1, 3), self.position]),
                       joints=self.joints + 1)

    def mirrored(self, plane: Plane, rename) -> "Shape":
        """The mirror image across ``plane`` (triangles turned so they still face out), joints
        renamed by ``rename(name)``."""
        return replace(self, names=[rename(n) for n in self.names], position=plane.reflect(self.position),
                       vertices=plane.reflect(self.vertices), normals=plane.reflect_directions(self.normals),
                       triangles=self.triangles[:, ::-1].copy())


def bind_matrices(ch: Character) -> np.ndarray:
    """(J, 4, 4) float64 bind-space matrix of every joint."""
    return np.stack([bind_world(ch, i) for i in range(ch.skeleton.joint_count)])


def append_shape(ch: Character, shape: Shape, root_modeling=None) -> Character:
    """``ch`` with ``shape`` added as a new shape (identity rest rotations, the root's modeling
    rotation ``root_modeling``), its skin appended to the character's."""
    names, parents, off, rest, mod = skeleton_arrays(ch)
    taken = set(names) & set(shape.names)
    if taken:
        raise EditError(f"joint name {sorted(taken)[0]!r} is taken: choose another name")
    j0 = len(names)
    par = shape.parent
    pos = shape.position
    s_off = np.where(par[:, None] >= 0, pos - pos[np.maximum(par, 0)], pos)
    s_mod = quat.identity(len(shape.names))
    if root_modeling is not None:
        s_mod[par < 0] = quat.normalize(np.asarray(root_modeling, np.float64))
    names += list(shape.names)
    parents += [None if p < 0 else shape.names[p] for p in par]
    off = np.concatenate([off, s_off])
    rest = np.concatenate([rest, quat.identity(len(shape.names))])
    mod = np.concatenate([mod, s_mod])
    ib_new = np.tile(np.eye(4), (len(pos), 1, 1))
    ib_new[:, :3, 3] = -pos
    old = ch.skin
    if old is None:
        ib_old = np.linalg.inv(bind_matrices(ch))
        v0 = n0 = np.zeros((0, 3))
        t0, j_old, w_old, c_old = np.zeros((0, 3), np.int64), np.zeros((0, 4), np.int64), np.zeros((0, 4)), None
    else:
        ib_old, v0, n0, t0 = old.inverse_bind, old.rest_vertices, old.rest_normals, old.triangles
        j_old, w_old, c_old = old.joints.astype(np.int64), old.weights, old.colors
    cols = None
    if shape.colors is not None or c_old is not None:
        a = c_old if c_old is not None else np.tile(np.float32(OTHER_COLOR), (len(v0), 1))
        b = shape.colors if shape.colors is not None else np.tile(np.float32(OTHER_COLOR), (len(shape.vertices), 1))
        cols = np.concatenate([a, b])
    skin = Skin(np.concatenate([v0, shape.vertices]), np.concatenate([n0, shape.normals]),
                np.concatenate([t0, shape.triangles + len(v0)]), np.concatenate([j_old, shape.joints + j0]),
                np.concatenate([w_old, shape.weights]), np.concatenate([ib_old, ib_new]), colors=cols,
                name=old.name if old is not None else ch.name)
    return rebuild(ch, names, parents, off, rest, mod, skin=skin)


def attach(ch: Character, shape: Shape, onto: int | None, t: float) -> Character:
    """Add ``shape`` (in bind space); with ``onto``, merge it there at time ``t`` so that at t it
    stands where it is in ``ch``'s bind space carried along by ``onto``'s pose (its root must sit
    at ``onto``'s bind position), and moves with ``onto`` afterwards."""
    if onto is None:
        return append_shape(ch, shape)
    _, _, wr = pose_now(ch, t)
    b_rot = quat.from_matrix(bind_world(ch, onto)[:3, :3])
    carry = quat.multiply(wr[onto], quat.conjugate(b_rot))
    before = _components(ch)
    new = append_shape(ch, shape, carry)
    merged = Merge(part=shape.names[0], onto=ch.skeleton.names[onto], time=t).apply(new)
    if before is not None and _components(merged) > before:
        raise EditError(f"the part does not overlap the shape of {ch.skeleton.names[onto]!r}: draw it overlapping "
                        "(or leave out onto to add it as a shape of its own)")
    if merged.skin is not None and merged.skin.colors is not None and shape.colors is not None:
        merged.skin.colors = _seam_colours(merged.skin, np.concatenate([new.skin.colors, shape.colors]))
    return merged


def _seam_colours(skin: Skin, inputs) -> np.ndarray:
    """The union gives the vertices it makes on the seam a neutral grey; give each the mean
    colour of its neighbours that came from the inputs instead (a few rings in from the seam)."""
    cols = np.asarray(skin.colors, np.float32).copy()
    seam = np.float32(SEAM_GREY)
    if np.any(np.all(np.asarray(inputs, np.float32) == seam, axis=1)):
        return cols                              # grey was drawn: the seam cannot be told apart
    grey = np.all(cols == seam, axis=1)
    if not grey.any():
        return cols
    t = skin.triangles.astype(np.int64)
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    for _ in range(4):
        known = ~grey
        acc = np.zeros_like(cols, dtype=np.float64)
        cnt = np.zeros(len(cols))
        use = grey[e[:, 0]] & known[e[:, 1]]
        np.add.at(acc, e[use, 0], cols[e[use, 1]])
        np.add.at(cnt, e[use, 0], 1.0)
        fill = cnt > 0
        cols[fill] = (acc[fill] / cnt[fill, None]).astype(np.float32)
        grey &= ~fill
        if not grey.any():
            break
    return cols


def _components(ch: Character) -> int | None:
    if ch.skin is None or not len(ch.skin.triangles):
        return None
    return int(mesh_edit.mesh_components(ch.skin.triangles, ch.skin.vertex_count).max()) + 1


def character_planes(points, vertices=None, triangles=None) -> list[Plane]:
    spacing = mesh_spacing(vertices, triangles) if vertices is not None and triangles is not None else 0.0
    return symmetry_planes(points, sampling=1.5 * spacing)


def _unique_prefix(names, want: str) -> str:
    taken = set(names)
    prefix, k = want, 2
    while any(n == f"{prefix}_root" or n.startswith(f"{prefix}_") and n[len(prefix) + 1:].isdigit() for n in taken):
        prefix = f"{want}_{k}"
        k += 1
    return prefix


def _name(x, what, default):
    if x is None:
        return default
    if not isinstance(x, str) or not x or any(c in x for c in ",=#\n"):
        raise EditError(f"{what} must be a non-empty name without , = #, got {x!r}")
    return x


class Sketch(Op):
    """A part from a stroke, added as a shape or merged onto a joint (see the module docstring)."""
    name, keys = "sketch", ("points", "view", "depth", "onto", "name_", "time", "mirror", "color", "thickness")
    optional = ("depth", "onto", "name_", "time", "mirror", "color", "thickness")

    def _apply(self, ch):
        t = 0.0 if self.time is None else check_number(self.time, "time")
        names = ch.skeleton.names
        prefix = _unique_prefix(names, _name(self.name_, "name", "part"))
        thickness = 1.0 if self.thickness is None else check_number(self.thickness, "thickness", *THICKNESS, open_=False)
        if not ch.skeleton.joint_count:
            return self._first_part(ch, prefix, thickness)
        _, wp, wr = pose_now(ch, t)
        view = "front" if self.view is None else self.view
        on_surface = self.depth == SURFACE
        depth = 0.0 if self.depth is None or on_surface else self.depth
        onto_name = NEAREST if on_surface and self.onto is None else self.onto
        if on_surface and (ch.skin is None or not len(ch.skin.triangles)):
            raise EditError("sketch: depth \"surface\" needs a character with a mesh to draw on")
        if onto_name == NEAREST:
            onto = nearest_joint(wp, self.points, view_frame(view, depth))
        else:
            onto = joint(ch, onto_name, "onto") if onto_name is not None else None
        twin = None
        if self.mirror not in (None, False):
            twin = _unique_prefix(names + [prefix], f"{prefix}_mirror" if self.mirror is True
                                  else _name(self.mirror, "mirror", None))
        anchor = None if onto is None else wp[onto]
        part = sketch_part(self.points, view, depth, prefix, anchor=anchor, color=self.color, thickness=thickness)
        if on_surface:
            # the drawing plane through the surface under the part's root (the character as
            # posed at t, seen along the view): the root then sits on that surface
            depth = surface_depth(ch, wp, wr, part.character.skeleton.rest_world()[0][0], part.frame[:3, 2])
            part = sketch_part(self.points, view, depth, prefix, anchor=anchor, color=self.color,
                               thickness=thickness)
        shape = Shape.of_part(part.character)
        to_bind = np.eye(4)
        if onto is not None:
            world = np.eye(4)
            world[:3, :3], world[:3, 3] = quat.to_matrix(wr[onto]), wp[onto]
            bind = bind_world(ch, onto)
            to_bind = bind @ np.linalg.inv(world)
            shape = shape.transformed(to_bind).with_root(f"{prefix}_root", bind[:3, 3])
        plane = self._plane(ch, part, to_bind, shape) if twin is not None else None
        if onto is not None:
            _refuse_inside(ch, shape, ch.skeleton.names[onto])
        new = attach(ch, shape, onto, t)
        if plane is not None:
            mirror = shape.mirrored(plane, lambda n: twin + n[len(prefix):])
            other = None
            if onto is not None:
                bind_pos = bind_matrices(ch)[:, :3, 3]
                target = plane.reflect(bind_pos[onto])[0]
                other = int(np.argmin(np.linalg.norm(bind_pos - target, axis=1)))
                mirror = mirror.transformed(_translation(bind_pos[other] - mirror.position[0]))
            new = attach(new, mirror, other, t)
        return new

    def _first_part(self, ch, prefix, thickness):
        """The first part of an empty character (a session that starts with ``sketch``)."""
        if self.onto is not None or self.mirror not in (None, False):
            raise EditError("sketch: the character is empty: its first part has nothing to go onto or mirror across")
        part = sketch_part(self.points, "front" if self.view is None else self.view,
                           0.0 if self.depth is None else self.depth, prefix, color=self.color, thickness=thickness)
        out = part.character
        out.name = ch.name
        return out

    @staticmethod
    def _plane(ch, part, to_bind, shape) -> Plane:
        if ch.skin is not None and ch.skin.vertex_count:
            planes = character_planes(ch.skin.rest_vertices, ch.skin.rest_vertices, ch.skin.triangles)
        else:
            planes = character_planes(bind_matrices(ch)[:, :3, 3])
        view_dir = to_bind[:3, :3] @ part.frame[:3, 2]
        plane = choose_plane(planes, prefer_normal=view_dir, part_points=shape.position)
        if plane is None:
            raise EditError("mirror: the character has no symmetry plane to mirror the part across")
        return plane


def surface_depth(ch: Character, world_pos, world_rot, point, toward_viewer) -> float:
    """The depth (metres along the view direction, as ``view_frame`` takes it) of the first
    surface of ``ch`` posed at (world_pos (J, 3), world_rot (J, 4)) that a ray from the viewer
    through ``point`` (3,) meets; EditError where it meets none. ``toward_viewer`` (3,) is the
    drawing plane's z (−view direction)."""
    v, _ = skin_vertices(ch.skin, world_pos, world_rot)
    v = np.asarray(v, np.float64)
    tri = v[ch.skin.triangles.astype(np.int64)]
    d = -np.asarray(toward_viewer, np.float64)
    d /= np.linalg.norm(d)
    p = np.asarray(point, np.float64)
    reach = float(np.ptp(v, axis=0).max() + np.abs(v - p).max()) + 1.0
    hit = _ray_hits(p - reach * d, d, tri)
    if not len(hit):
        raise EditError("sketch: the stroke is not over the character's surface (depth \"surface\" "
                        "needs a part drawn over the body)")
    first = p - reach * d + hit.min() * d
    return float(first @ d)


def _ray_hits(origin, direction, tri) -> np.ndarray:
    """Distances (H,) along a ray (origin (3,), unit direction (3,)) to the triangles (T, 3, 3)
    it crosses (Möller–Trumbore)."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    h = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(det) > 1e-15
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin - tri[:, 0]
    u = inv * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    w = inv * (q @ direction)
    t = inv * np.einsum("ij,ij->i", e2, q)
    return t[ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 0)]


def empty_character(name: str = "creature") -> Character:
    """A character with no joints and no skin: what a session holds before its first sketch."""
    return Character(name, Skeleton([], np.zeros(0, np.int64), np.zeros((0, 3))), None)


def _refuse_inside(ch: Character, shape: Shape, onto: str) -> None:
    """EditError when the part (its mesh in bind space) lies wholly inside the character's
    mesh: the union would not change, the part would vanish into the body."""
    s = ch.skin
    if s is None or not len(s.triangles) or not len(shape.triangles):
        return
    body = mesh_edit.closed_manifold(s.rest_vertices, s.triangles)
    part = mesh_edit.closed_manifold(shape.vertices, shape.triangles)
    if body is None or part is None:
        return
    grown = (body + part).volume() - body.volume()
    if grown <= INSIDE_SHARE * part.volume():
        raise EditError(f"the part lies entirely inside the shape of {onto!r}: draw it reaching out of the body")


def nearest_joint(positions, points, frame) -> int:
    """The joint (of world ``positions`` (J, 3)) nearest the region a stroke encloses in its
    drawing plane (``frame``: plane → world): its distance in the plane to the region (0
    inside) and off the plane, combined."""
    import shapely

    local = (np.asarray(positions, np.float64) - frame[:3, 3]) @ frame[:3, :3]
    region = shapely.Polygon(as_points(points))
    if not region.is_valid:
        region = shapely.make_valid(region)
    planar = shapely.distance(region, shapely.points(local[:, :2]))
    return int(np.argmin(np.hypot(planar, local[:, 2])))


def _translation(d) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = d
    return m


def _shape_of(ch: Character, r: int) -> tuple[Shape, np.ndarray]:
    """The shape rooted at r as a Shape (bind space) and its vertex mask in the skin."""
    sk = ch.skeleton
    sub = sk.subtree(r)
    mask = subtree_mask(ch, r)
    local = np.full(sk.joint_count, -1, np.int64)
    local[sub] = np.arange(len(sub))
    parent = np.array([-1 if i == r else local[sk.parent[i]] for i in sub], np.int64)
    pos = bind_matrices(ch)[sub, :3, 3]
    s = ch.skin
    if s is None:
        return Shape([sk.names[i] for i in sub], parent, pos, np.zeros((0, 3)), np.zeros((0, 3)),
                     np.zeros((0, 3), np.int64), np.zeros((0, 4), np.int64), np.zeros((0, 4), np.float32)), \
            np.zeros(0, bool)
    verts = mesh_edit.part_vertices(s, mask)
    idx = np.nonzero(verts)[0]
    remap = np.full(s.vertex_count, -1, np.int64)
    remap[idx] = np.arange(len(idx))
    tri = s.triangles[np.all(verts[s.triangles], axis=1)]
    j = local[s.joints[idx].astype(np.int64)]
    w = s.weights[idx].copy()
    w[j < 0] = 0.0
    w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-30)
    j = np.where(j < 0, 0, j)
    return Shape([sk.names[i] for i in sub], parent, pos, s.rest_vertices[idx].astype(np.float64),
                 s.rest_normals[idx].astype(np.float64), remap[tri], j, w,
                 None if s.colors is None else s.colors[idx]), verts


def _shape_root(ch, name) -> int:
    r = joint(ch, name, "part")
    if ch.skeleton.parent[r] >= 0:
        raise EditError(f"part {name!r} is not a shape root: cut it off first")
    return r


class MirrorPart(Op):
    """The mirror image of the shape rooted at ``part`` as a new shape named ``{as}{name}``,
    across the symmetry plane of the rest of the character (of several, the one parallel to
    the part's own plane of symmetry, else the one the part lies farthest from). A shape with bound motion is
    refused (a mirrored motion would turn the other way: bind the twin afterwards)."""
    name, keys = "mirror", ("part", "prefix")
    optional = ("prefix",)

    def _apply(self, ch):
        r = _shape_root(ch, self.part)
        prefix = _name(self.prefix, "'as'", "mirror_")
        mask = subtree_mask(ch, r)
        names = ch.skeleton.names
        if any(c.target_joints and mask[names.index(c.target_joints[0])] for c in ch.chains):
            raise EditError(f"part {self.part!r} carries bound motion: mirror it before binding motion")
        shape, verts = _shape_of(ch, r)
        if ch.skin is not None and np.any(~verts):
            rest = ch.skin.rest_vertices[~verts]
            planes = character_planes(rest, ch.skin.rest_vertices, ch.skin.triangles)
        else:
            planes = character_planes(bind_matrices(ch)[~mask, :3, 3])
        # A sketched part is symmetric about its own drawing plane: mirror across the plane of the
        # rest that is parallel to it (a body drawn side-on is symmetric about more than one).
        points = shape.vertices if len(shape.vertices) else shape.position
        own = character_planes(points, shape.vertices, shape.triangles) if len(shape.vertices) else []
        plane = choose_plane(planes, prefer_normal=own[0].normal if own else None, part_points=points)
        if plane is None:
            raise EditError("mirror: the rest of the character has no symmetry plane")
        clash = [prefix + n for n in shape.names if prefix + n in names]
        if clash:
            raise EditError(f"mirror would reuse joint name {clash[0]!r}: pick another 'as'")
        return append_shape(ch, shape.mirrored(plane, lambda n: prefix + n))


class TransformPart(Op):
    """Scale the shape rooted at ``part`` by ``scale`` about its root, turn it about its root by
    ``rotate`` (degrees about world x, y, z, in that order) and move it by ``move`` (x, y, z
    metres). Its motion is kept: rotations do not change with size or place, and a turn
    carries the bones' rest directions and the mesh (the joints keep their axes)."""
    name, keys = "transform", ("part", "scale", "move", "rotate")
    optional = ("scale", "move", "rotate")

    def _apply(self, ch):
        r = _shape_root(ch, self.part)
        s = 1.0 if self.scale is None else check_number(self.scale, "scale", 0.0, None)
        m = _vector(self.move, "move", "x, y, z metres")
        turn = _rotation(_vector(self.rotate, "rotate", "degrees about x, y, z"))
        names, parents, off, rest, mod = skeleton_arrays(ch)
        mask = subtree_mask(ch, r)
        inner = mask.copy()
        inner[r] = False
        off[inner] = s * off[inner] @ turn.T
        off[r] += m
        skin = "keep"
        if ch.skin is not None:
            old = ch.skin
            ib = old.inverse_bind.copy()
            bind = np.linalg.inv(ib[mask])
            centre = np.linalg.inv(old.inverse_bind[r])[:3, 3]
            bind[:, :3, 3] = centre + s * (bind[:, :3, 3] - centre) @ turn.T
            ib[mask] = np.linalg.inv(bind)
            v = old.rest_vertices.astype(np.float64)
            n = old.rest_normals.astype(np.float64)
            sel = mesh_edit.part_vertices(old, mask)
            v[sel] = centre + s * (v[sel] - centre) @ turn.T
            n[sel] = n[sel] @ turn.T
            skin = Skin(v, n, old.triangles, old.joints, old.weights, ib, colors=old.colors, name=old.name)
        return rebuild(ch, names, parents, off, rest, mod, skin=skin)


def _vector(x, what, unit) -> np.ndarray:
    if x is None:
        return np.zeros(3)
    v = np.asarray(x if isinstance(x, list) else [], np.float64) if not isinstance(x, str) else np.zeros(0)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise EditError(f"{what} must be three finite numbers ({unit})")
    return v


def _rotation(degrees) -> np.ndarray:
    """(3, 3) the turn about world x, then y, then z by ``degrees`` (3,)."""
    out = np.eye(3)
    for axis, a in enumerate(np.radians(degrees)):
        c, s_ = np.cos(a), np.sin(a)
        i, j = [k for k in range(3) if k != axis]
        m = np.eye(3)
        m[i, i], m[i, j], m[j, i], m[j, j] = c, -s_, s_, c
        if axis == 1:
            m = m.T                     # about y: z → x is the positive turn
        out = m @ out
    return out
