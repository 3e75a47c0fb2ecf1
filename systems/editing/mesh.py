"""Mesh side of the skeletal edits (paper §6, DESIGN §4 "Editing"): cut the skin with a plane and
cap both openings, cut a part out, join two skins with a boolean union and re-skin the seam.

Everything works in the skin's bind space on plain arrays: vertices (V, 3) float32, normals
(V, 3) float32, triangles (T, 3) int32, joints (V, 4) uint16, weights (V, 4) float32. Joint
indices are remapped through caller-given tables so the skeletal operation decides which joint
each piece's vertices follow.

The cut is local: only the connected region of the mesh on the plane's positive side that
holds vertices of the part being cut (``seed``) is separated, so other limbs that happen to
cross the same plane are not touched. A closed (watertight, consistently oriented) input gives
closed pieces: the crossing triangles are split along the plane with one shared vertex per cut
edge and every cross-section loop is closed by a fan around its centroid.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from animesh.components.skin import Skin

SEAM_BLEND_RINGS = 6          # a union's seam is smoothed over this many rings either side
SEAM_BLEND_STEPS = 30         # umbrella steps of that smoothing, the band's rim held
SEAM_BLEND_LAMBDA = 0.5


@dataclass
class MeshPiece:
    """One side of a cut. vertices/normals (N, 3) float64; triangles (T, 3) int64;
    src (N,) int64 nearest original vertex (to carry joints and weights); new (N,) bool."""

    vertices: np.ndarray
    normals: np.ndarray
    triangles: np.ndarray
    src: np.ndarray
    new: np.ndarray


def _edges(tris):
    return np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])


def cut_region(vertices, triangles, point, normal, seed):
    """(V,) bool: vertices strictly on the positive side of the plane that are connected, through
    positive vertices, to a ``seed`` vertex — the region a cut separates."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    v = np.asarray(vertices, np.float64)
    n = np.asarray(normal, np.float64)
    n = n / max(np.linalg.norm(n), 1e-300)
    d = (v - np.asarray(point, np.float64)) @ n
    pos = d > 0.0
    e = _edges(np.asarray(triangles, np.int64))
    e = e[pos[e[:, 0]] & pos[e[:, 1]]]
    nv = len(v)
    g = coo_matrix((np.ones(len(e), np.int8), (e[:, 0], e[:, 1])), shape=(nv, nv))
    _, labels = connected_components(g, directed=False)
    chosen = np.unique(labels[pos & np.asarray(seed, bool)])
    return pos & np.isin(labels, chosen), d


def plane_cut(vertices, normals, triangles, point, normal, seed) -> tuple[MeshPiece, MeshPiece]:
    """Cut a closed mesh by the plane through ``point`` with ``normal`` (3,), separating the
    positive-side region connected to ``seed`` (V,) bool. Returns (positive piece, rest), both
    capped. Vertices exactly on the plane count as the negative side."""
    v = np.asarray(vertices, np.float64)
    nrm = np.asarray(normals, np.float64)
    f = np.asarray(triangles, np.int64)
    n = np.asarray(normal, np.float64)
    n = n / max(np.linalg.norm(n), 1e-300)
    inside, d = cut_region(v, f, point, n, seed)
    cnt = inside[f].sum(axis=1)
    f_in, f_out, fx = f[cnt == 3], f[cnt == 0], f[(cnt > 0) & (cnt < 3)]
    cx = inside[fx].sum(axis=1)
    # Rotate each crossing triangle so its lone vertex (alone on its side) comes first; a cyclic
    # shift keeps the orientation.
    lone_is_in = cx == 1
    flag = np.where(lone_is_in[:, None], inside[fx], ~inside[fx])
    shift = np.argmax(flag, axis=1)
    order = (shift[:, None] + np.arange(3)[None]) % 3
    fx = np.take_along_axis(fx, order, axis=1)
    a, b, c = fx[:, 0], fx[:, 1], fx[:, 2]
    # One new vertex per cut edge, shared by the two triangles along it.
    pairs = np.concatenate([np.stack([a, b], 1), np.stack([a, c], 1)])
    key = np.sort(pairs, axis=1)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    m = len(fx)
    ab, ac = inv[:m], inv[m:]
    p0, p1 = uniq[:, 0], uniq[:, 1]
    t = d[p0] / (d[p0] - d[p1])
    ev = v[p0] + t[:, None] * (v[p1] - v[p0])
    en = nrm[p0] + t[:, None] * (nrm[p1] - nrm[p0])
    en /= np.maximum(np.linalg.norm(en, axis=1, keepdims=True), 1e-12)
    esrc = np.where(t < 0.5, p0, p1)
    ne = len(uniq)
    # Boundary half-edges of the positive piece: lone-positive faces keep (ab → ac),
    # lone-negative faces leave (ac → ab) to it.
    hx = np.where(lone_is_in, ab, ac)
    hy = np.where(lone_is_in, ac, ab)
    loop = _loop_labels(hx, hy, ne)
    nl = int(loop.max()) + 1 if ne else 0
    cen = np.zeros((nl, 3))
    np.add.at(cen, loop, ev)
    cen /= np.maximum(np.bincount(loop, minlength=nl), 1)[:, None]
    csrc = np.zeros(nl, np.int64)
    if nl:
        first = np.full(nl, -1)
        first[loop[::-1]] = np.arange(ne)[::-1]
        csrc = esrc[first]
    lh = loop[hx]
    pieces = []
    for positive in (True, False):
        keep = inside if positive else ~inside
        base_f = f_in if positive else f_out
        old_idx = np.nonzero(keep)[0]
        remap = np.full(len(v), -1, np.int64)
        remap[old_idx] = np.arange(len(old_idx))
        o_e = len(old_idx)
        o_c = o_e + ne
        lone_here = lone_is_in if positive else ~lone_is_in
        ra, rb, rc = remap[a], remap[b], remap[c]
        tris = [remap[base_f],
                np.stack([ra, o_e + ab, o_e + ac], 1)[lone_here],
                np.stack([o_e + ab, rb, rc], 1)[~lone_here],
                np.stack([o_e + ab, rc, o_e + ac], 1)[~lone_here]]
        if positive:
            tris.append(np.stack([o_c + lh, o_e + hy, o_e + hx], 1))
        else:
            tris.append(np.stack([o_c + lh, o_e + hx, o_e + hy], 1))
        cap_n = np.broadcast_to(-n if positive else n, (nl, 3))
        pieces.append(MeshPiece(
            vertices=np.concatenate([v[old_idx], ev, cen]),
            normals=np.concatenate([nrm[old_idx], en, cap_n]),
            triangles=np.concatenate(tris).astype(np.int64),
            src=np.concatenate([old_idx, esrc, csrc]),
            new=np.concatenate([np.zeros(o_e, bool), np.ones(ne + nl, bool)])))
    return pieces[0], pieces[1]


def _loop_labels(hx, hy, n):
    """Label the closed loops formed by half-edges hx[i] → hy[i] over n cut vertices."""
    nxt = np.full(n, -1, np.int64)
    nxt[hx] = hy
    label = np.full(n, -1, np.int64)
    cur = 0
    for s in range(n):
        if label[s] >= 0:
            continue
        x = s
        while x >= 0 and label[x] < 0:
            label[x] = cur
            x = nxt[x]
        cur += 1
    return label


def _piece_skin_arrays(skin: Skin, piece: MeshPiece, joint_map):
    """Joints/weights of a piece carried from each vertex's ``src`` and remapped with
    ``joint_map`` (J_old,) → new joint index; duplicate influences after the remap are summed."""
    j = np.asarray(joint_map, np.int64)[skin.joints[piece.src].astype(np.int64)]
    w = skin.weights[piece.src].copy()
    changed = np.any(j != skin.joints[piece.src], axis=1) | piece.new
    j, w = merge_duplicate_influences(j, w, changed)
    return j.astype(np.uint16), w


def merge_duplicate_influences(j, w, rows):
    """Sum weights of repeated joints in the given rows (others untouched, bit for bit)."""
    j = j.copy()
    w = w.copy()
    idx = np.nonzero(rows)[0]
    if len(idx) == 0:
        return j, w
    jj, ww = j[idx], w[idx].astype(np.float64)
    for a in range(4):
        for b in range(a + 1, 4):
            same = (jj[:, a] == jj[:, b]) & (ww[:, b] > 0)
            ww[same, a] += ww[same, b]
            ww[same, b] = 0.0
    order = np.argsort(-ww, axis=1, kind="stable")
    jj = np.take_along_axis(jj, order, 1)
    ww = np.take_along_axis(ww, order, 1)
    ww /= np.maximum(ww.sum(axis=1, keepdims=True), 1e-30)
    jj[ww == 0] = jj[:, :1].repeat(4, 1)[ww == 0]
    j[idx], w[idx] = jj, ww.astype(np.float32)
    return j, w


def seed_vertices(skin: Skin, part_joints) -> np.ndarray:
    """(V,) bool: vertices whose strongest influence is a joint of the part ((J,) bool)."""
    top = skin.joints[np.arange(skin.vertex_count), np.argmax(skin.weights, axis=1)]
    return np.asarray(part_joints, bool)[top]


def cut_skin(skin: Skin, point, normal, part_joints, pos_map, neg_map, inverse_bind, keep=(True, True)):
    """Cut ``skin`` by the plane; the positive region seeded by ``part_joints`` (J_old,) bool is
    separated. ``pos_map``/``neg_map`` (J_old,) map the old joints of each piece's vertices to
    the new skeleton's indices; ``inverse_bind`` (J_new, 4, 4). ``keep`` picks which pieces
    stay. Returns (Skin, piece (V',) int8: 1 for the positive piece, 0 for the rest)."""
    pos, neg = plane_cut(skin.rest_vertices, skin.rest_normals, skin.triangles, point, normal,
                         seed_vertices(skin, part_joints))
    parts, tags = [], []
    for piece, jmap, tag, k in ((neg, neg_map, 0, keep[1]), (pos, pos_map, 1, keep[0])):
        if k:
            parts.append((piece, *_piece_skin_arrays(skin, piece, jmap)))
            tags.append(np.full(len(piece.vertices), tag, np.int8))
    return _assemble(skin, parts, inverse_bind), np.concatenate(tags)


def _assemble(skin: Skin, parts, inverse_bind) -> Skin:
    verts, norms, tris, js, ws, cols = [], [], [], [], [], []
    off = 0
    for piece, j, w in parts:
        verts.append(piece.vertices)
        norms.append(piece.normals)
        tris.append(piece.triangles + off)
        js.append(j)
        ws.append(w)
        if skin.colors is not None:
            cols.append(skin.colors[piece.src])
        off += len(piece.vertices)
    return Skin(rest_vertices=np.concatenate(verts), rest_normals=np.concatenate(norms),
                triangles=np.concatenate(tris), joints=np.concatenate(js), weights=np.concatenate(ws),
                inverse_bind=inverse_bind, colors=np.concatenate(cols) if cols else None, name=skin.name)


def mesh_components(triangles, vertex_count) -> np.ndarray:
    """(V,) int component label of each vertex (connected through triangle edges)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    e = _edges(np.asarray(triangles, np.int64))
    g = coo_matrix((np.ones(len(e), np.int8), (e[:, 0], e[:, 1])), shape=(vertex_count, vertex_count))
    return connected_components(g, directed=False)[1]


def part_vertices(skin: Skin, part_joints) -> np.ndarray:
    """(V,) bool: vertices of the connected components whose vertices mostly follow the part."""
    lab = mesh_components(skin.triangles, skin.vertex_count)
    seed = seed_vertices(skin, part_joints).astype(np.float64)
    nl = lab.max() + 1 if len(lab) else 0
    frac = np.bincount(lab, seed, nl) / np.maximum(np.bincount(lab, minlength=nl), 1)
    return frac[lab] > 0.5


def subset_skin(skin: Skin, vertex_mask, joint_map, inverse_bind) -> Skin:
    """The triangles whose vertices are all in ``vertex_mask``, joints remapped."""
    keep = np.asarray(vertex_mask, bool)
    idx = np.nonzero(keep)[0]
    remap = np.full(skin.vertex_count, -1, np.int64)
    remap[idx] = np.arange(len(idx))
    tri = skin.triangles[np.all(keep[skin.triangles], axis=1)]
    piece = MeshPiece(skin.rest_vertices[idx].astype(np.float64), skin.rest_normals[idx].astype(np.float64),
                      remap[tri], idx, np.zeros(len(idx), bool))
    return _assemble(skin, [(piece, *_piece_skin_arrays(skin, piece, joint_map))], inverse_bind)


def _closed_surface(triangles, vertex_count) -> bool:
    """Every directed edge used once and its reverse once: a closed, consistently oriented surface."""
    e = _edges(np.asarray(triangles, np.int64))
    key = np.sort(e[:, 0] * vertex_count + e[:, 1])
    if len(key) and np.any(key[1:] == key[:-1]):
        return False
    rev = e[:, 1] * vertex_count + e[:, 0]
    pos = np.minimum(np.searchsorted(key, rev), max(len(key) - 1, 0))
    return bool(len(key) == 0 or np.all(key[pos] == rev))


def _clip_to_box(v, t, lo, hi):
    """Split a closed mesh at the face planes of the box [lo, hi]: the triangles wholly beyond a
    plane go to the far part, the rest stays near and is closed again by a fan over each
    boundary loop (just beyond the plane, so outside the box). No triangle is split and no
    original vertex moves. Returns (vertices (N, 3) float64: the V original ones then the fan
    centres, near triangles (T, 3), cap (T,) bool, far triangles (F, 3) in original indices),
    or None where a boundary loop is not simple."""
    verts = np.asarray(v, np.float64)
    tris = np.asarray(t, np.int64)
    cap = np.zeros(len(tris), bool)
    far = []
    for axis in range(3):
        for sign, bound in ((1.0, hi[axis]), (-1.0, lo[axis])):
            beyond = sign * (verts[:, axis] - bound) > 0
            out = np.all(beyond[tris], axis=1)
            if not out.any():
                continue
            far.append(tris[out & ~cap])
            tris, cap = tris[~out], cap[~out]
            # Boundary half-edges x → y of the near part: their reverse went with the far part.
            # Both ends lie beyond the plane, so only the near triangles touching it are looked at.
            n = len(verts)
            band = tris[np.any(beyond[tris], axis=1)]
            e = _edges(band)
            e = e[beyond[e[:, 0]] & beyond[e[:, 1]]]
            key = np.sort(e[:, 0] * n + e[:, 1])
            rev = e[:, 1] * n + e[:, 0]
            pos = np.minimum(np.searchsorted(key, rev), len(key) - 1)
            bnd = e[key[pos] != rev]
            ids, hx = np.unique(bnd[:, 0], return_inverse=True)
            hy = np.minimum(np.searchsorted(ids, bnd[:, 1]), len(ids) - 1)
            if len(ids) != len(bnd) or np.any(ids[hy] != bnd[:, 1]):
                return None          # a vertex where the boundary touches itself
            loop = _loop_labels(hx, hy, len(ids))
            nl = int(loop.max()) + 1
            cen = np.zeros((nl, 3))
            np.add.at(cen, loop, verts[ids])
            cen /= np.bincount(loop, minlength=nl)[:, None]
            fan = np.stack([n + loop[hx], bnd[:, 1], bnd[:, 0]], 1)
            verts = np.concatenate([verts, cen])
            tris = np.concatenate([tris, fan])
            cap = np.concatenate([cap, np.ones(len(fan), bool)])
    return verts, tris, cap, (np.concatenate(far) if far else np.zeros((0, 3), np.int64))


def closed_manifold(vertices, triangles, face_id=None):
    """A manifold3d solid of the mesh (vertices (N, 3), triangles (T, 3)), or None when it is
    not closed and consistently oriented. manifold3d 3.x reports that in ``status()``, 4.x
    raises ``ManifoldError`` from the constructor; both read as None here."""
    import manifold3d
    kw = {} if face_id is None else {"face_id": np.ascontiguousarray(face_id, np.uint32)}
    mesh = manifold3d.Mesh(vert_properties=np.ascontiguousarray(vertices, np.float32),
                           tri_verts=np.ascontiguousarray(triangles, np.uint32), **kw)
    try:
        solid = manifold3d.Manifold(mesh)
    except getattr(manifold3d, "ManifoldError", RuntimeError):
        return None
    return solid if solid.status() == manifold3d.Error.NoError else None


def _local_union(av, at, bv, bt):
    """Boolean union of two closed meshes computed where their bounding boxes overlap: both are
    split at the faces of that overlap box (plus a margin), the near parts closed and unioned by
    manifold3d, the closing fans dropped and the far triangles put back unchanged.
    Returns (vertices (N, 3) float32, triangles (T, 3) int64, source (N,) int64: index into
    the stacked input vertices [av; bv], -1 for new vertices), or None when there is nothing
    to gain or the pieces do not give a closed surface (the caller unions the whole meshes)."""
    lo = np.maximum(av.min(0), bv.min(0))
    hi = np.minimum(av.max(0), bv.max(0))
    if np.any(lo > hi):
        return None
    # Any margin will do: what lies wholly beyond a face plane lies outside the other mesh's box.
    margin = 1e-3 * float(np.linalg.norm(hi - lo)) + 1e-6
    lo, hi = lo - margin, hi + margin
    sides = [_clip_to_box(av, at, lo, hi), _clip_to_box(bv, bt, lo, hi)]
    if any(s is None for s in sides) or not any(len(s[3]) for s in sides):
        return None
    # A face id per triangle keeps manifold3d from re-triangulating coplanar triangles, which
    # could drop the boundary vertices that the far triangles are stitched to.
    # The two sides' face ids follow on from each other, so a union triangle's id says which
    # input triangle (and which side) it came from whatever manifold3d does with run ids
    # (4.x merges the runs of two meshes that were never given an original id).
    first = len(sides[0][1])
    mans = [closed_manifold(s[0], s[1], face_id=start + np.arange(len(s[1]), dtype=np.uint32))
            for s, start in zip(sides, (0, first))]
    if any(m is None for m in mans):
        return None
    out = (mans[0] + mans[1]).to_mesh()
    ov = np.asarray(out.vert_properties, np.float32)[:, :3]
    ot = np.asarray(out.tri_verts, np.int64)
    face = np.asarray(out.face_id, np.int64)
    all_cap = np.concatenate([sides[0][2], sides[1][2]])
    if len(face) != len(ot) or (len(face) and (face.min() < 0 or face.max() >= len(all_cap))):
        return None
    is_cap = all_cap[face]
    # Which input vertex each union vertex is (manifold3d keeps input coordinates exactly).
    nv = [len(av), len(bv)]
    src = np.concatenate([np.arange(nv[0]), nv[0] + np.arange(nv[1])])
    # Only vertices of the near parts can be in the union.
    near = np.concatenate([np.unique(sides[0][1][sides[0][1] < nv[0]]),
                           nv[0] + np.unique(sides[1][1][sides[1][1] < nv[1]])])
    hit = _exact_match(np.concatenate([av, bv])[near], ov)
    source = np.where(hit >= 0, near[np.maximum(hit, 0)], -1)
    final = np.full(len(src), -1, np.int64)
    final[source[source >= 0]] = np.nonzero(source >= 0)[0]
    far = np.concatenate([sides[0][3], sides[1][3] + nv[0]])
    missing = np.unique(far[final[far] < 0])
    final[missing] = len(ov) + np.arange(len(missing))
    v = np.concatenate([ov, np.concatenate([av, bv])[missing].astype(np.float32)])
    t = np.concatenate([ot[~is_cap], final[far]])
    source = np.concatenate([source, src[missing]])
    keep, t = np.unique(t, return_inverse=True)     # drops the fan centres with the fans
    v, t, source = v[keep], t.reshape(-1, 3), source[keep]
    if not _closed_surface(t, len(v)):
        return None
    return v, t, source


def union_skins(a: Skin, b: Skin, inverse_bind, seam_radius=None, local=True,
                blend_rings: int | None = None) -> tuple[Skin, np.ndarray]:
    """Boolean union of two closed skins (same joint index space) by manifold3d, with the skin
    weights recomputed near the seam only: new vertices (on the intersection curve) take half
    the weights of the nearest vertex of each input; input vertices closer than
    ``seam_radius`` to a new vertex blend in the other input's nearest weights, fading to 0 at
    the radius; every other vertex keeps its weights bit for bit. ``local``: union only where
    the bounding boxes overlap (:func:`_local_union`; the whole meshes where that fails).
    ``blend_rings`` (default SEAM_BLEND_RINGS): the seam's crease is smoothed over that many
    rings of vertices either side of the intersection curve (RigMesh blends its seams the same
    way; :func:`blend_seam`), 0 for the bare union.
    Returns (Skin, seam (V,) bool: vertices whose weights were recomputed or that moved)."""
    from scipy.spatial import cKDTree

    res = _local_union(a.rest_vertices, a.triangles, b.rest_vertices, b.triangles) if local else None
    if res is not None:
        ov, ot, match = res
    else:
        ma, mb = closed_manifold(a.rest_vertices, a.triangles), closed_manifold(b.rest_vertices, b.triangles)
        if ma is None or mb is None:
            raise ValueError("merge needs closed (watertight, consistently oriented) meshes on both sides")
        out = (ma + mb).to_mesh()
        ov = np.asarray(out.vert_properties, np.float32)[:, :3]
        ot = np.asarray(out.tri_verts, np.int64)
        match = _exact_match(np.concatenate([a.rest_vertices, b.rest_vertices]), ov)
    side = np.concatenate([np.zeros(a.vertex_count, np.int8), np.ones(b.vertex_count, np.int8)])
    src_j = np.concatenate([a.joints, b.joints])
    src_w = np.concatenate([a.weights, b.weights])
    src_n = np.concatenate([a.rest_normals, b.rest_normals])
    old = match >= 0
    joints = np.zeros((len(ov), 4), np.uint16)
    weights = np.zeros((len(ov), 4), np.float32)
    normals = np.zeros((len(ov), 3), np.float32)
    joints[old], weights[old], normals[old] = src_j[match[old]], src_w[match[old]], src_n[match[old]]
    new_idx = np.nonzero(~old)[0]
    seam = ~old
    if len(new_idx):
        if seam_radius is None:
            e = ot[:, :2]
            seam_radius = 3.0 * float(np.median(np.linalg.norm(ov[e[:, 0]] - ov[e[:, 1]], axis=1)))
        box = (ov[new_idx].min(0) - seam_radius, ov[new_idx].max(0) + seam_radius)
        ta, tb = _NearTree(a.rest_vertices, box), _NearTree(b.rest_vertices, box)
        _, ia = ta.query(ov[new_idx])
        _, ib = tb.query(ov[new_idx])
        joints[new_idx], weights[new_idx] = _blend(a.joints[ia], a.weights[ia], b.joints[ib], b.weights[ib], 0.5)
        normals[new_idx] = _face_normals_at(ov, ot, new_idx)
        # Only old vertices inside the seam's box can be within the radius of a new one.
        cand = np.nonzero(old & np.all((ov >= box[0]) & (ov <= box[1]), axis=1))[0]
        dist, _ = cKDTree(ov[new_idx]).query(ov[cand], distance_upper_bound=seam_radius)
        near = cand[np.isfinite(dist)]
        if len(near):
            alpha = 0.5 * (1.0 - dist[np.isfinite(dist)] / seam_radius)
            from_b = side[match[near]] == 1
            other_j = np.empty((len(near), 4), np.uint16)
            other_w = np.empty((len(near), 4), np.float32)
            if np.any(~from_b):
                _, k = tb.query(ov[near[~from_b]])
                other_j[~from_b], other_w[~from_b] = b.joints[k], b.weights[k]
            if np.any(from_b):
                _, k = ta.query(ov[near[from_b]])
                other_j[from_b], other_w[from_b] = a.joints[k], a.weights[k]
            joints[near], weights[near] = _blend(joints[near], weights[near], other_j, other_w, alpha)
            seam[near] = True
    rings = SEAM_BLEND_RINGS if blend_rings is None else int(blend_rings)
    if len(new_idx) and rings > 0:
        ov, band = blend_seam(ov, ot, ~old, rings)
        normals[band] = _face_normals_at(ov, ot, np.nonzero(band)[0])
        seam |= band
    cols = None
    if a.colors is not None and b.colors is not None:
        cols = np.full((len(ov), 3), 0.8, np.float32)
        cols[old] = np.concatenate([a.colors, b.colors])[match[old]]
    return Skin(rest_vertices=ov, rest_normals=normals, triangles=ot, joints=joints, weights=weights,
                inverse_bind=inverse_bind, colors=cols, name=a.name), seam


def blend_seam(vertices, triangles, seam, rings: int, steps: int = SEAM_BLEND_STEPS):
    """Smooth the crease of a union along its seam: umbrella smoothing of the vertices up to
    ``rings`` edges from a ``seam`` (V,) bool vertex, its strength fading from full on the
    seam to 0 past the band, everything else held — the band relaxes toward a membrane
    spanning the two parts, a fillet in place of the crease. vertices (V, 3) float32,
    triangles (T, 3). Returns (vertices (V, 3) float32, band (V,) bool: the vertices moved)."""
    from scipy import sparse
    n = len(vertices)
    t = np.asarray(triangles, np.int64)
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    adj = sparse.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                            shape=(n, n)).tocsr()
    adj.data[:] = 1.0
    ring = np.full(n, -1, np.int64)
    ring[np.asarray(seam, bool)] = 0
    front = np.asarray(seam, bool)
    for k in range(1, rings + 1):
        front = (adj @ front.astype(np.float64) > 0) & (ring < 0)
        ring[front] = k
    band = ring >= 0
    idx = np.nonzero(band)[0]
    strength = (1.0 - ring[idx] / (rings + 1.0))[:, None]
    deg = np.asarray(adj.sum(axis=1)).ravel()[idx][:, None]
    sub = adj[idx]
    v = np.asarray(vertices, np.float64).copy()
    for _ in range(steps):
        lap = (sub @ v) / np.maximum(deg, 1) - v[idx]
        v[idx] += SEAM_BLEND_LAMBDA * strength * lap
    return v.astype(np.float32), band


class _NearTree:
    """Nearest-vertex queries for points inside ``box`` (lo, hi): a KD-tree of the vertices in
    the box grown by its own size, exact because a query whose answer is farther than that
    margin falls back to a tree of all vertices."""

    def __init__(self, vertices, box):
        from scipy.spatial import cKDTree
        lo, hi = box
        self.margin = float(np.max(hi - lo)) + 1e-9
        inside = np.all((vertices >= lo - self.margin) & (vertices <= hi + self.margin), axis=1)
        self.vertices, self.idx = vertices, np.nonzero(inside)[0]
        self.tree = cKDTree(vertices[self.idx]) if len(self.idx) else None

    def query(self, points):
        from scipy.spatial import cKDTree
        if self.tree is not None:
            d, k = self.tree.query(points)
            if np.all(d <= self.margin):
                return d, self.idx[k]
        return cKDTree(self.vertices).query(points)


def _exact_match(src, query) -> np.ndarray:
    """Index into ``src`` (N, 3) float32 of each ``query`` row with identical coordinates, or -1."""
    s = np.ascontiguousarray(src, np.float32).view(np.dtype((np.void, 12))).ravel()
    q = np.ascontiguousarray(query, np.float32).view(np.dtype((np.void, 12))).ravel()
    order = np.argsort(s, kind="stable")
    ss = s[order]
    pos = np.clip(np.searchsorted(ss, q), 0, max(len(ss) - 1, 0))
    hit = (ss[pos] == q) if len(ss) else np.zeros(len(q), bool)
    return np.where(hit, order[pos], -1)


def _blend(ja, wa, jb, wb, alpha):
    """(1-alpha)·(ja, wa) + alpha·(jb, wb), keeping the four strongest influences."""
    alpha = np.broadcast_to(np.asarray(alpha, np.float64), (len(ja),))[:, None]
    j = np.concatenate([ja, jb], axis=1).astype(np.int64)
    w = np.concatenate([wa * (1 - alpha), wb * alpha], axis=1)
    for x in range(8):
        for y in range(x + 1, 8):
            same = (j[:, x] == j[:, y]) & (w[:, y] > 0)
            w[same, x] += w[same, y]
            w[same, y] = 0.0
    order = np.argsort(-w, axis=1, kind="stable")[:, :4]
    j = np.take_along_axis(j, order, 1)
    w = np.take_along_axis(w, order, 1)
    w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-30)
    return j.astype(np.uint16), w.astype(np.float32)


def _face_normals_at(v, t, idx):
    mark = np.zeros(len(v), bool)
    mark[idx] = True
    t = t[np.any(mark[t], axis=1)]      # only the triangles around the wanted vertices count
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]).astype(np.float64)
    vn = np.zeros((len(v), 3))
    for k in range(3):
        np.add.at(vn, t[:, k], fn)
    out = vn[idx]
    return (out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)).astype(np.float32)


def transform_vertices(skin: Skin, vertex_mask, matrix) -> Skin:
    """A copy of ``skin`` with the masked rest vertices (and normals) moved by a rigid 4×4."""
    m = np.asarray(matrix, np.float64)
    v = skin.rest_vertices.astype(np.float64)
    nrm = skin.rest_normals.astype(np.float64)
    k = np.asarray(vertex_mask, bool)
    v[k] = v[k] @ m[:3, :3].T + m[:3, 3]
    nrm[k] = nrm[k] @ m[:3, :3].T
    return Skin(rest_vertices=v, rest_normals=nrm, triangles=skin.triangles, joints=skin.joints,
                weights=skin.weights, inverse_bind=skin.inverse_bind, colors=skin.colors, name=skin.name)
