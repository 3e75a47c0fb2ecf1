"""Static meshes (OBJ, PLY, STL, OFF through trimesh; glTF without a skin through our reader)
as single-joint characters: a shape that the modeling tools can rig later.

The one joint, ``root``, sits at the origin with identity rest rotation; every vertex has weight
1 on it and the inverse bind matrix is the identity, so the rest pose shows the mesh unchanged.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from components.character import Character
from components.skeleton import Skeleton
from components.skin import Skin
from engine.errors import FormatError

STATIC_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")


def vertex_normals(v: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (V, 3) float64; +Y where a vertex has no area."""
    n = np.zeros_like(v, dtype=np.float64)
    if len(tri):
        fn = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
        for c in range(3):
            np.add.at(n, tri[:, c], fn)
    ln = np.linalg.norm(n, axis=1)
    n[ln < 1e-20] = (0.0, 1.0, 0.0)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def read_mesh(g, mi: int, where: str, warnings: list[str]) -> dict:
    """Mesh ``mi``'s primitives concatenated: positions (V,3), normals (V,3), triangles (T,3),
    colors (V,3) or None, joints / weights lists of (V,4) per set (empty when unskinned)."""
    mesh = g.ref("meshes", mi, where)
    pos, nrm, tris, cols, js, wts, base = [], [], [], [], [], [], 0
    for pi, prim in enumerate(mesh.get("primitives", [])):
        at = prim.get("attributes", {})
        pw = f"mesh {mi} primitive {pi}"
        if "POSITION" not in at:
            raise g.fail(f"{pw} has no POSITION")
        v = g.accessor(at["POSITION"], f"{pw} POSITION")[:, :3].astype(np.float64)
        nv = len(v)
        if "indices" in prim:
            idx = g.accessor(prim["indices"], f"{pw} indices")[:, 0].astype(np.int64)
            if len(idx) and (idx.max() >= nv or idx.min() < 0):
                raise g.fail(f"{pw}: vertex index {int(idx.max())} out of range ({nv} vertices)")
        else:
            idx = np.arange(nv)
        mode = prim.get("mode", 4)
        if mode == 4:
            t = idx[: len(idx) // 3 * 3].reshape(-1, 3)
        elif mode == 5 and len(idx) >= 3:
            k = np.arange(len(idx) - 2)
            t = np.stack([idx[k], idx[k + 1 + (k % 2)], idx[k + 2 - (k % 2)]], axis=1)
        elif mode == 6 and len(idx) >= 3:
            k = np.arange(1, len(idx) - 1)
            t = np.stack([np.full_like(k, idx[0]), idx[k], idx[k + 1]], axis=1)
        else:
            warnings.append(f"{pw}: mode {mode} has no triangles; only its vertices are kept")
            t = np.zeros((0, 3), dtype=np.int64)
        n = g.accessor(at["NORMAL"], f"{pw} NORMAL")[:, :3] if "NORMAL" in at else vertex_normals(v, t)
        c = g.accessor(at["COLOR_0"], f"{pw} COLOR_0")[:, :3].astype(np.float64) if "COLOR_0" in at else None
        sets = []
        while f"JOINTS_{len(sets)}" in at and f"WEIGHTS_{len(sets)}" in at:
            k = len(sets)
            sets.append((g.accessor(at[f"JOINTS_{k}"], f"{pw} JOINTS_{k}"), g.accessor(at[f"WEIGHTS_{k}"], f"{pw} WEIGHTS_{k}")))
        for a, nm in [(x, f"JOINTS/WEIGHTS_{i}") for i, s in enumerate(sets) for x in s] + [(n, "NORMAL")] + ([(c, "COLOR_0")] if c is not None else []):
            if len(a) != nv:
                raise g.fail(f"{pw}: {nm} has {len(a)} elements, POSITION has {nv}")
        pos.append(v)
        nrm.append(n)
        tris.append(t + base)
        cols.append(c)
        js.append(np.concatenate([s[0] for s in sets], axis=1) if sets else None)
        wts.append(np.concatenate([s[1] for s in sets], axis=1).astype(np.float64) if sets else None)
        base += nv
    if not pos:
        raise g.fail(f"mesh {mi} has no primitives")
    if any(x is None for x in js) and not all(x is None for x in js):
        raise g.fail(f"mesh {mi}: some primitives have JOINTS_0/WEIGHTS_0 and others do not")
    width = max((x.shape[1] for x in js if x is not None), default=0)
    pad = lambda a: np.pad(a, ((0, 0), (0, width - a.shape[1])))  # noqa: E731
    colors = None
    if any(c is not None for c in cols):
        colors = np.concatenate([c if c is not None else np.ones((len(p), 3)) for c, p in zip(cols, pos)])
    return {"positions": np.concatenate(pos), "normals": np.concatenate(nrm), "triangles": np.concatenate(tris),
            "colors": colors, "joints": np.concatenate([pad(x) for x in js]) if width else None,
            "weights": np.concatenate([pad(x) for x in wts]) if width else None}


def single_joint_character(name: str, vertices, triangles, normals=None, colors=None) -> Character:
    """Character with one joint ``root`` and the mesh bound entirely to it.

    vertices : (V, 3); triangles : (T, 3) int; normals : (V, 3) or None (computed)."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if not np.all(np.isfinite(v)):
        raise FormatError(f"{name}: mesh has NaN or infinite vertex positions")
    n = vertex_normals(v, t) if normals is None else np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    joints = np.zeros((len(v), 4), dtype=np.uint16)
    weights = np.zeros((len(v), 4), dtype=np.float32)
    weights[:, 0] = 1.0
    skin = Skin(v, n, t, joints, weights, np.eye(4)[None].copy(), colors=colors, name=name)
    skel = Skeleton(["root"], [-1], np.zeros((1, 3)))
    return Character(name=name, skeleton=skel, skin=skin, meta={"static": True})


def gltf_static_character(g, warnings: list[str]) -> Character:
    """All meshes of an unskinned glTF (a ``GltfFile``) in world space, as one static shape."""
    from components import quat
    from .gltf_skin import node_parents, node_trs
    nodes = g.items("nodes")
    parent = node_parents(g)
    world = [None] * len(nodes)

    def matrix(i):
        if world[i] is None:
            t, r, s = node_trs(g, i)
            m = np.eye(4)
            m[:3, :3] = quat.to_matrix(r) * s
            m[:3, 3] = t
            world[i] = m if parent[i] < 0 else matrix(parent[i]) @ m
        return world[i]

    vs, ns, ts, cs, base = [], [], [], [], 0
    for i, nd in enumerate(nodes):
        if "mesh" not in nd:
            continue
        m = read_mesh(g, nd["mesh"], f"node {i} mesh", warnings)
        w = matrix(i)
        vs.append(m["positions"] @ w[:3, :3].T + w[:3, 3])
        ns.append(m["normals"] @ np.linalg.inv(w[:3, :3]))  # inverse transpose for normals
        ts.append(m["triangles"] + base)
        cs.append(m["colors"] if m["colors"] is not None else np.ones((len(m["positions"]), 3)))
        base += len(m["positions"])
    if not vs:
        raise g.fail("no meshes")
    n = np.concatenate(ns)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-20)
    return single_joint_character(g.path.stem, np.concatenate(vs), np.concatenate(ts), n, np.concatenate(cs))


def load_static_mesh(path: str | Path) -> Character:
    """A mesh file as a single-joint :class:`Character` (see the module doc)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".glb", ".gltf"):
        from .gltf_import import GltfFile
        warnings: list[str] = []
        ch = gltf_static_character(GltfFile(path), warnings)
        ch.meta["warnings"] = warnings
        return ch
    if suffix not in STATIC_SUFFIXES:
        raise FormatError(f"{path.name}: unknown mesh format {suffix!r} (expected one of {', '.join(STATIC_SUFFIXES)})")
    if not path.is_file():
        raise FormatError(f"{path}: file not found")
    import trimesh
    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:  # trimesh raises many kinds; the user needs one line
        raise FormatError(f"{path.name}: cannot read mesh ({type(e).__name__}: {e})".splitlines()[0]) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.vertices) == 0:
        raise FormatError(f"{path.name}: no triangle mesh in the file")
    colors = None
    try:
        vc = np.asarray(mesh.visual.vertex_colors)
        if mesh.visual.kind == "vertex" and vc.shape == (len(mesh.vertices), 4):
            colors = vc[:, :3] / 255.0
    except AttributeError:
        pass
    return single_joint_character(path.stem, np.asarray(mesh.vertices), np.asarray(mesh.faces),
                                  np.asarray(mesh.vertex_normals), colors)
