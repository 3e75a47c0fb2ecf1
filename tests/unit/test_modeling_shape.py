"""The inflated shape to the standard of RigMesh and Monster Mash: smooth everywhere (no cone
at the root, no crease along the rim), round ends, a resolution that follows the part's own
size rather than its absolute scale, and a shaky pen's stroke smoothed rather than refused.
Dihedral angles are measured between adjacent triangles of the output mesh; heights are read
off the mesh's front surface above the drawing plane."""
from __future__ import annotations

import numpy as np
import pytest
import shapely
import trimesh

from animesh.systems.modeling.inflate import locate, triangle_switches
from animesh.systems.modeling.part import sketch_part
from animesh.systems.modeling.stroke import clean_stroke
from support import strokes
from support.meshcheck import dihedral_angles, self_intersections


def _front_height(part, xy) -> np.ndarray:
    """(N,) the height of the part's front surface above the drawing-plane points (N, 2)."""
    m = part.mesh
    z = np.zeros(len(m.plane.points))
    np.maximum.at(z, m.planar, m.vertices[:, 2])
    tri, bary = locate(m.plane.points, m.plane.triangles, np.asarray(xy, np.float64))
    return np.einsum("nk,nk->n", bary, z[m.plane.triangles[tri]])


def _closed(skin):
    m = trimesh.Trimesh(skin.rest_vertices.astype(np.float64), skin.triangles, process=False)
    return m.is_watertight and m.is_winding_consistent and m.euler_number == 2 and m.volume > 0


def test_a_cat_head_with_ears_is_smooth_everywhere():
    part = sketch_part(strokes.cat_head())
    s = part.character.skin
    d = dihedral_angles(s.rest_vertices, s.triangles)
    assert np.percentile(d, 99) < 25.0
    assert np.percentile(d, 50) < 8.0
    # no cone at the root: around the top the height falls quadratically (a quarter as much
    # at half the distance), where a cone's falls linearly (half as much)
    centre = part.mesh.vertices[np.argmax(part.mesh.vertices[:, 2]), :2]
    top = _front_height(part, centre[None])[0]
    around = np.c_[np.cos(np.linspace(0, 2 * np.pi, 24, endpoint=False)),
                   np.sin(np.linspace(0, 2 * np.pi, 24, endpoint=False))]
    drop = {r: float(np.mean(top - _front_height(part, centre + r * around))) for r in (0.05, 0.1)}
    assert 0 < drop[0.05] < 0.4 * drop[0.1]


@pytest.mark.parametrize("radius", [0.02, 0.05, 0.5])
def test_a_stick_has_round_ends(radius):
    part = sketch_part(strokes.stick(radius))
    tip = 6.0 * radius                         # the stick runs from −6 R to 6 R along x
    for sign in (1, -1):
        h = _front_height(part, [[sign * (tip - 0.3 * radius), 0.0], [sign * (tip - 2.0 * radius), 0.0]])
        assert h[0] >= 0.6 * radius            # a hemisphere: 0.71 R
        assert abs(h[1] - radius) < 0.05 * radius   # a round cross-section along the stick


def test_the_same_ellipse_at_any_scale_gets_the_same_resolution():
    counts = {s: sketch_part(strokes.ellipse(a=s, b=s / 2)).character.skin.vertex_count for s in (0.15, 1.5)}
    assert max(counts.values()) <= 1.25 * min(counts.values())


def test_triangle_area_switch_is_written_in_fixed_point():
    for area in (1.37e-5, 2.5e-9, 0.5, 123.4):
        opts = triangle_switches(area)
        assert "e" not in opts.lower().replace("yq", "")    # Triangle would read 'e' as a switch
        value = float(opts[opts.index("a") + 1:opts.index("Y")])
        assert value == pytest.approx(area, rel=1e-3)


@pytest.mark.parametrize("name", ["ellipse", "star", "hand"])
def test_the_common_strokes_stay_smooth(name):
    s = sketch_part(strokes.GOOD[name]).character.skin
    assert np.percentile(dihedral_angles(s.rest_vertices, s.triangles), 99) < 32.0


def _turning(p) -> float:
    """Total absolute turning of a closed polygon (M, 2), in turns: 1 for a convex one."""
    d = np.roll(p, -1, axis=0) - p
    a = np.arctan2(d[:, 1], d[:, 0])
    return float(np.abs(np.angle(np.exp(1j * (np.roll(a, -1) - a)))).sum() / (2 * np.pi))


def test_a_sawtooth_pen_circle_is_smoothed_not_refused():
    p = strokes.sawtooth_circle()
    part = sketch_part(p)
    s = part.character.skin
    assert _closed(s) and self_intersections(s.rest_vertices, s.triangles) == 0
    assert np.percentile(dihedral_angles(s.rest_vertices, s.triangles), 99) < 25.0
    assert _turning(part.outline) < 1.5                # the teeth are gone: a convex outline
    assert _turning(p) > 100


def test_a_noisy_circle_is_smoothed_and_stays_within_the_stroke():
    p = strokes.noisy_circle(noise=0.005)
    outline = clean_stroke(p).points
    assert _turning(outline) < 0.25 * _turning(p)      # the pen's jitter is mostly gone
    part = sketch_part(p)
    assert _closed(part.character.skin)
    tri = part.character.skin.rest_vertices.astype(np.float64)[part.character.skin.triangles][:, :, :2]
    silhouette = shapely.union_all(shapely.polygons(tri))
    assert shapely.hausdorff_distance(silhouette.boundary, shapely.Polygon(p).boundary) <= 0.02 * 0.2
