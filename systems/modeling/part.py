"""A stroke and a view in, a rigged part out (RigMesh §4): :func:`sketch_part`.

The stroke's points are in the drawing plane of a view: ``x`` along the screen's right, ``y``
along its up (metres). The plane faces the view and lies ``depth`` metres along the view
direction from the world origin (0: through the origin; negative: toward the camera). The part
is symmetric about that plane. Views are named as elsewhere (``front`` looks along −Z with +Y
up, so x, y are world X, Y; ``side`` looks along −X, screen right is −Z; ``top`` looks down,
screen up is −Z; ``back``), or given as a direction ``[x, y, z]`` or ``{"direction": [...],
"up": [...]}``.

Resolution follows the part's own size, never the absolute scale: the outline's spacing at
each point is the local radius over 3.5 (a finger or an ear's tip is sampled finer than a
round blob), between 1/1500 and 1/120 of the outline's length; a stroke whose thin parts are
narrower than 1/500 of its outline's length is refused as too thin.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from animesh.components.character import Character
from animesh.components.skeleton import Skeleton
from animesh.components.skin import Skin
from animesh.engine.errors import UserError
from animesh.systems.matching.views import as_view
from animesh.systems.modeling.axis import ChordalAxis, OutlineDistance, chordal_axis
from animesh.systems.modeling.inflate import InflatedMesh, inflate, vertex_normals
from animesh.systems.modeling.rig import AxisSkeleton, axis_skeleton, part_weights, vertex_bones
from animesh.systems.modeling.stroke import Outline, StrokeError, check_simple, clean_stroke, resample

BOUNDARY_POINTS = 120
MAX_BOUNDARY_POINTS = 1500
THIN = 4.5                  # outline spacing ≤ local radius / THIN
GRADING = 1.15              # neighbouring outline spacings differ by at most this factor
MIN_OUTLINE_POINTS = 24
THICKNESS = (0.2, 2.0)      # front-to-back depth / round
DEFAULT_COLOR = (0.86, 0.55, 0.42)


@dataclass
class SketchedPart:
    """character : the part as a one-shape Character (world space, rest = bind pose);
    stroke : the cleaned stroke; outline (M, 2) the resampled outline in the drawing plane;
    axis : its pruned chordal axis; rig : the skeleton in the plane; mesh : the inflated mesh
    in the part's local frame; frame (4, 4) local → world; seconds : time per stage."""

    character: Character
    stroke: Outline
    outline: np.ndarray
    axis: ChordalAxis
    rig: AxisSkeleton
    mesh: InflatedMesh
    frame: np.ndarray
    seconds: dict = field(default_factory=dict)

    def summary(self) -> dict:
        ch = self.character
        return {"name": ch.name, "joints": ch.skeleton.names, "parents": ch.skeleton.parent.tolist(),
                "vertices": int(ch.skin.vertex_count), "triangles": int(len(ch.skin.triangles)),
                "outline_points": int(len(self.outline)), "axis_nodes": int(len(self.axis.nodes)),
                "pruned_branches": int(self.axis.pruned), "reversed": bool(self.stroke.reversed),
                "closed_gap": round(float(self.stroke.gap), 9), "trimmed_overshoot": bool(self.stroke.trimmed),
                "seconds": {k: round(v, 6) for k, v in self.seconds.items()}}


MAX_DEPTH_METRES = 1000.0  # a drawing plane's distance from the origin (as `model --depth` takes it)


def view_frame(view="front", depth=0.0) -> np.ndarray:
    """(4, 4) float64 from the drawing plane's frame (x right, y up, z toward the viewer) to
    world, for a view as :func:`systems.matching.views.as_view` takes it (or a dict with
    ``direction`` and ``up``)."""
    if isinstance(view, dict):
        if set(view) - {"direction", "up"} or "direction" not in view:
            raise UserError("a view object has 'direction' and optionally 'up'")
        view = (view["direction"], view.get("up", (0.0, 1.0, 0.0)))
    try:
        v = as_view(view)
        axes = v.matrix()
    except (TypeError, ValueError):
        raise UserError(f"view {view!r}: use front, back, side, top, [x, y, z] or "
                        "{\"direction\": [x, y, z], \"up\": [x, y, z]}") from None
    try:
        depth = float(depth)
    except (TypeError, ValueError, OverflowError):
        raise UserError(f"depth must be a number of metres, got {str(depth)[:40]!r}") from None
    if not np.isfinite(depth) or abs(depth) > MAX_DEPTH_METRES:
        raise UserError(f"depth {depth:g}: expected a finite number of metres from -{MAX_DEPTH_METRES:g} "
                        f"to {MAX_DEPTH_METRES:g}")
    d = np.asarray(v.direction, np.float64)
    d = d / np.linalg.norm(d)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2] = axes[0], axes[1], -d
    m[:3, 3] = depth * d
    return m


def _outline_at(stroke: Outline, count: int) -> np.ndarray:
    q = resample(stroke.points, count)
    check_simple(q, "the resampled outline")
    return q


def _resolve(stroke: Outline):
    """(outline (M, 2), distance, axis, spacing) at the resolution the stroke needs.

    The outline's spacing follows the part's own thickness, so it does not depend on the
    absolute scale: at each outline point at most the radius of the nearest axis node over
    THIN (finer at a thin finger or an ear's tip, coarser round a blob), between
    1/MAX_BOUNDARY_POINTS and 1/BOUNDARY_POINTS of the outline's length, changing by at most
    GRADING from one point to the next. ``spacing`` is the median spacing."""
    from scipy.spatial import cKDTree

    perimeter = stroke.perimeter
    finest, coarsest = perimeter / MAX_BOUNDARY_POINTS, perimeter / BOUNDARY_POINTS
    count = BOUNDARY_POINTS
    while True:
        try:
            q = _outline_at(stroke, count)
            break
        except StrokeError:
            # two sides closer than the spacing: resample finer, or the part is too thin
            if count >= MAX_BOUNDARY_POINTS:
                raise StrokeError("the stroke is too thin to inflate: two of its sides come closer than "
                                  f"1/{MAX_BOUNDARY_POINTS} of its outline's length") from None
            count = min(count * 2, MAX_BOUNDARY_POINTS)
    rough = chordal_axis(q, OutlineDistance(q), refine=False)
    thin = float(np.percentile(rough.radius, 20))
    if thin < 1.5 * finest:
        need = 2.0 * 1.5 * finest
        raise StrokeError(f"the stroke is too thin to inflate: it is {2 * thin:.3g} m across in places, "
                          f"under the {need:.3g} m an outline {perimeter:.3g} m long needs")
    _, near = cKDTree(rough.nodes).query(q)
    h = np.clip(np.minimum(rough.radius[near], _bend_radius(q)) / THIN, finest, coarsest)
    h = _graded(h, GRADING)
    for _ in range(4):
        out = _resample_by(stroke.points, q, h)
        try:
            check_simple(out, "the resampled outline")
        except StrokeError:
            h = np.maximum(0.5 * h, finest)
            continue
        dist = OutlineDistance(out)
        step = np.linalg.norm(np.roll(out, -1, axis=0) - out, axis=1)
        return out, dist, chordal_axis(out, dist), float(np.median(step))
    raise StrokeError("the stroke is too thin to inflate: its resampled outline touches itself")


def _bend_radius(q: np.ndarray, stride: int = 2) -> np.ndarray:
    """(M,) the radius of the circle through each outline point and its ``stride``-th
    neighbours either side: small at a sharp tip, where the axis' radius is not."""
    a, b, c = np.roll(q, stride, axis=0), q, np.roll(q, -stride, axis=0)
    ab, bc, ca = (np.linalg.norm(x - y, axis=1) for x, y in ((a, b), (b, c), (c, a)))
    cross = np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    return ab * bc * ca / np.maximum(2.0 * cross, 1e-300)


def _graded(h: np.ndarray, rate: float) -> np.ndarray:
    """The largest spacing (M,) ≤ h along a closed outline whose neighbours differ by at most
    a factor ``rate``."""
    h = h.copy()
    for _ in range(len(h)):
        lim = np.minimum(np.roll(h, 1), np.roll(h, -1)) * rate
        if np.all(h <= lim):
            break
        h = np.minimum(h, lim)
    return h


def _resample_by(points: np.ndarray, at: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Points along the closed polygon ``points`` spaced by the spacing ``h`` (M,) wanted at
    the points ``at`` (M, 2) (interpolated along the arc), starting at points[0]."""
    from scipy.spatial import cKDTree
    loop = np.concatenate([points, points[:1]])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(loop, axis=0), axis=1))])
    total = arc[-1]
    fine = resample(points, max(4 * len(at), 400))
    s_fine = np.arange(len(fine)) * (total / len(fine))
    _, k = cKDTree(at).query(fine)
    density = 1.0 / h[k]
    levels = np.concatenate([[0.0], np.cumsum(density * (total / len(fine)))])
    n = max(int(round(levels[-1])), MIN_OUTLINE_POINTS)
    want = np.arange(n) * (levels[-1] / n)
    s = np.interp(want, levels, np.concatenate([s_fine, [total]]))
    return np.stack([np.interp(s, arc, loop[:, 0]), np.interp(s, arc, loop[:, 1])], axis=1)


def sketch_part(points, view="front", depth=0.0, name: str = "part", anchor=None, color=None,
                thickness: float = 1.0) -> SketchedPart:
    """A rigged part from a stroke (N, 2) drawn in ``view`` at ``depth`` (see the module
    docstring). Joints are named ``{name}_0`` (the root), ``{name}_1`` … in depth-first order.
    anchor (3,) world point: the joint nearest it (in the plane) becomes the root. color (3,) in
    [0, 1]. thickness: the part's depth front to back as a share of round (0.2–2; 1 round).
    Raises StrokeError (one line) for a stroke that cannot be a part."""
    t0 = time.perf_counter()
    frame = view_frame(view, depth)
    try:
        thickness = float(thickness)
    except (TypeError, ValueError):
        raise UserError(f"thickness must be a number (0.2 to 2 of round), got {thickness!r}") from None
    if not THICKNESS[0] <= thickness <= THICKNESS[1]:
        raise UserError(f"thickness = {thickness:g} is outside [{THICKNESS[0]:g}, {THICKNESS[1]:g}] of round")
    stroke = clean_stroke(points)
    t1 = time.perf_counter()
    outline, dist, axis, spacing = _resolve(stroke)
    t2 = time.perf_counter()
    mesh = inflate(outline, axis, spacing, dist)
    if thickness != 1.0:
        mesh.vertices[:, 2] *= thickness
    t3 = time.perf_counter()
    local_anchor = None
    if anchor is not None:
        a = np.linalg.inv(frame) @ np.append(np.asarray(anchor, np.float64).reshape(3), 1.0)
        local_anchor = a[:2]
    rig = axis_skeleton(axis, local_anchor)
    to_world = frame[:3, :3]
    joints = rig.points @ to_world[:, :2].T + frame[:3, 3]
    parent = rig.parent
    offset = np.where(parent[:, None] >= 0, joints - joints[np.maximum(parent, 0)], joints)
    sk = Skeleton([f"{name}_{i}" for i in range(len(joints))], parent, offset)
    verts = mesh.vertices @ to_world.T + frame[:3, 3]
    bone_of = vertex_bones(mesh.plane.points, mesh.plane.triangles, mesh.plane.axis_vertex, rig.node_bone)
    jw, ww = part_weights(verts, mesh.triangles, sk, bone_of[mesh.planar], mesh.mirror())
    t4 = time.perf_counter()
    ib = np.tile(np.eye(4), (len(joints), 1, 1))
    ib[:, :3, 3] = -joints
    try:
        rgb = np.asarray(DEFAULT_COLOR if color is None else color, np.float64).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        rgb = np.zeros(0)
    if rgb.shape != (3,) or not np.all(np.isfinite(rgb)) or rgb.min() < 0 or rgb.max() > 1:
        raise UserError(f"color must be three numbers in [0, 1], got {str(color)[:40]!r}")
    skin = Skin(verts, vertex_normals(verts, mesh.triangles), mesh.triangles, jw, ww, ib,
                colors=np.tile(rgb.astype(np.float32), (len(verts), 1)), name=name)
    ch = Character(name, sk, skin)
    ch.meta["sketch"] = {"view_frame": frame.tolist()}
    return SketchedPart(ch, stroke, outline, axis, rig, mesh, frame,
                        {"stroke": t1 - t0, "axis": t2 - t1, "inflate": t3 - t2, "rig": t4 - t3,
                         "total": time.perf_counter() - t0})
