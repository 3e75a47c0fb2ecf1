"""Cut with a stroke: ``cut_stroke {points, view, depth?, time?}`` — a stroke drawn across a
part (an open polyline in the drawing plane of ``view``, as ``sketch`` takes it) cuts every
bone it crosses, as the character is posed at ``time`` (default 0), where it crosses it.

Each crossing is the paper's motion-preserving cut (:class:`systems.editing.skeleton_ops.Cut`)
at the crossing's fraction along the bone: the skeleton splits there, both halves keep their
world orientation at ``time`` and their motion, and the skin is cut by the plane through the
crossing normal to the bone (both openings capped). One cut per bone (the crossing nearest the
stroke's middle); a stroke that crosses no bone is refused in one line. Undo takes the whole
stroke back at once, as it is one entry of the edit log.
"""
from __future__ import annotations

import numpy as np

from animesh.systems.editing.base import EditError, Op, check_number, pose_now
from animesh.systems.editing.skeleton_ops import Cut
from animesh.systems.modeling.part import view_frame
from animesh.systems.modeling.stroke import as_points

EDGE = 0.02      # a crossing this close to either end of a bone (share of it) is moved inside


def stroke_crossings(joints_2d: np.ndarray, parent: np.ndarray, stroke: np.ndarray) -> dict[int, float]:
    """{bone end joint: fraction along the bone} where the open polyline ``stroke`` (N, 2)
    crosses the bones (parent → joint) of joints at ``joints_2d`` (J, 2) in the drawing plane;
    of several crossings of one bone, the one nearest the stroke's middle (by arc length)."""
    child = np.nonzero(parent >= 0)[0]
    if not len(child) or len(stroke) < 2:
        return {}
    a, b = joints_2d[parent[child]], joints_2d[child]            # bones (B, 2)
    p, q = stroke[:-1], stroke[1:]                                # stroke segments (S, 2)
    seg_len = np.linalg.norm(q - p, axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg_len)])
    mid = 0.5 * arc[-1]
    r, s = (b - a)[:, None, :], (q - p)[None, :, :]
    w = p[None, :, :] - a[:, None, :]
    den = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
    ok = np.abs(den) > 1e-300
    den = np.where(ok, den, 1.0)
    t_bone = (w[..., 0] * s[..., 1] - w[..., 1] * s[..., 0]) / den
    t_seg = (w[..., 0] * r[..., 1] - w[..., 1] * r[..., 0]) / den
    hit = ok & (t_bone > 0) & (t_bone < 1) & (t_seg >= 0) & (t_seg <= 1)
    out: dict[int, float] = {}
    for k in np.unique(np.nonzero(hit)[0]):
        segs = np.nonzero(hit[k])[0]
        along = arc[segs] + t_seg[k, segs] * seg_len[segs]
        j = segs[int(np.argmin(np.abs(along - mid)))]
        out[int(child[k])] = float(np.clip(t_bone[k, j], EDGE, 1.0 - EDGE))
    return out


class CutStroke(Op):
    """Cut every bone a stroke crosses (see the module docstring)."""
    name, keys = "cut_stroke", ("points", "view", "depth", "time")
    optional = ("view", "depth", "time")

    def _apply(self, ch):
        t = 0.0 if self.time is None else check_number(self.time, "time")
        stroke = as_points(self.points)
        if len(stroke) < 2:
            raise EditError("cut_stroke: a stroke needs at least 2 points")
        frame = view_frame("front" if self.view is None else self.view, 0.0 if self.depth is None else self.depth)
        _, wp, _ = pose_now(ch, t)
        local = (np.asarray(wp, np.float64) - frame[:3, 3]) @ frame[:3, :3]
        crossed = stroke_crossings(local[:, :2], ch.skeleton.parent, stroke)
        if not crossed:
            raise EditError("cut_stroke: the stroke crosses no bone: draw it across a part")
        names = ch.skeleton.names
        cuts = [(names[j], at) for j, at in sorted(crossed.items())]
        out = ch
        for bone_name, at in cuts:          # a cut leaves every other bone (its end, its offset) as it was
            out = Cut(bone=bone_name, at=at, time=t).apply(out)
        return out
