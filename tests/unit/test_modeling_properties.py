"""Modeling from scratch as properties: any simple outline a person might draw — wobbly, lopsided, drawn
either way round, starting anywhere, sampled sparsely or densely, anywhere and at any size —
becomes a closed manifold part without self-intersections whose silhouette is the outline, with
every joint inside and weights summing to 1."""
from __future__ import annotations

import numpy as np
import shapely
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from animesh.systems.modeling.part import sketch_part
from support.meshcheck import self_intersections, winding_numbers


@st.composite
def outlines(draw):
    """A star-shaped outline r(θ) = 1 + Σ a_k cos(kθ + φ_k), scaled, moved, resampled."""
    n = draw(st.integers(24, 600))
    k = np.arange(2, 7)
    amp = np.array([draw(st.floats(0.0, 0.5 / kk)) for kk in k])
    phase = np.array([draw(st.floats(0.0, 2 * np.pi)) for _ in k])
    stretch = draw(st.floats(0.3, 1.0))
    scale = draw(st.floats(0.05, 5.0))
    shift = np.array([draw(st.floats(-3, 3)), draw(st.floats(-3, 3))])
    t = np.linspace(0, 2 * np.pi, n, endpoint=False) + draw(st.floats(0, 2 * np.pi))
    r = 1.0 + (amp[:, None] * np.cos(k[:, None] * t[None] + phase[:, None])).sum(axis=0)
    p = scale * np.c_[r * np.cos(t), stretch * r * np.sin(t)] + shift
    if draw(st.booleans()):
        p = p[::-1]
    return p


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(outlines())
def test_any_simple_outline_becomes_a_closed_rigged_part(p):
    part = sketch_part(p)
    s = part.character.skin
    v = s.rest_vertices.astype(np.float64)
    m = trimesh.Trimesh(v, s.triangles, process=False)
    assert m.is_watertight and m.is_winding_consistent and m.euler_number == 2 and m.volume > 0
    assert self_intersections(v, s.triangles) == 0
    size = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    silhouette = shapely.union_all(shapely.polygons(v[s.triangles][:, :, :2]))
    assert shapely.hausdorff_distance(silhouette.boundary, shapely.Polygon(p).boundary) <= 0.02 * size
    pos, _ = part.character.skeleton.rest_world()
    assert np.all(winding_numbers(pos, v, s.triangles) > 0.99)
    np.testing.assert_allclose(s.weights.sum(axis=1), 1.0, atol=1e-5)
    assert int(s.joints.max()) < part.character.skeleton.joint_count
