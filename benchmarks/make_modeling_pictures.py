"""The pictures of docs/modeling.md: a smooth shaded close-up of a sketched cat head (one
stroke, ears and all), a body cut in two by a stroke (``cut_stroke``), and a body with a leg merged onto it (the seam blended) and a fin
sketched onto its flank with ``depth: "surface"``. Both are made by the same ``sketch`` edit
ops that ``animesh edit`` and sessions run.

    python -m animesh.benchmarks.make_modeling_pictures [--out docs/img]
"""
from __future__ import annotations

import argparse
import os

import numpy as np

from animesh.benchmarks.make_edit_picture import render_frames
from animesh.systems.editing.log import EditLog
from animesh.systems.editing.part_ops import empty_character
from animesh.systems.render.renderer import Camera

FUR = (0.86, 0.62, 0.42)
FIN = (0.42, 0.62, 0.86)


def cat_head(radius: float = 0.5) -> np.ndarray:
    """A head with two pointed ears, as one stroke (the marker rounds the corners)."""
    import shapely
    from shapely.geometry import Point, Polygon

    g = Point(0, 0).buffer(radius, quad_segs=64)
    for side in (-1, 1):
        g = g.union(Polygon([(side * 0.25 * radius, 0.7 * radius), (side * 0.95 * radius, 0.4 * radius),
                             (side * 0.75 * radius, 1.45 * radius)]))
    g = g.buffer(0.12 * radius).buffer(-0.12 * radius).buffer(-0.04 * radius).buffer(0.04 * radius)
    return np.asarray(g.exterior.coords)[:-1][::-1]


def creature_ops() -> list[dict]:
    """A body, a leg merged onto it, a fin sketched onto its flank (side view)."""
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    body = np.c_[0.45 * np.cos(t), 0.16 * np.sin(t) + 0.6]
    a = np.pi * np.linspace(0, 1, 100)
    leg = np.concatenate([np.c_[0.28 + 0.05 * np.cos(a), 0.62 + 0.05 * np.sin(a)],
                          np.c_[0.30 - 0.05 * np.cos(a), 0.12 - 0.05 * np.sin(a)]])
    fin = np.c_[-0.05 + 0.12 * np.cos(t), 0.68 + 0.05 * np.sin(t)]
    side = {"op": "sketch", "view": "side"}
    return [{**side, "points": body.tolist(), "name": "body", "color": list(FUR)},
            {**side, "points": leg.tolist(), "depth": -0.08, "onto": "nearest", "name": "leg", "color": list(FUR)},
            {**side, "points": fin.tolist(), "depth": "surface", "name": "fin", "color": list(FIN),
             "thickness": 0.4}]


def _still(ch, camera, size):
    frames, backend = render_frames(ch, [0.0], size, camera=camera,
                                    overlay=(np.zeros(0, np.int64), np.zeros(0, np.int16)))
    return frames[0], backend


def main(argv=None) -> int:
    from PIL import Image
    ap = argparse.ArgumentParser(prog="python -m animesh.benchmarks.make_modeling_pictures",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join("docs", "img"))
    ap.add_argument("--size", default="360x300")
    a = ap.parse_args(argv)
    size = tuple(int(x) for x in a.size.lower().split("x"))
    os.makedirs(a.out, exist_ok=True)
    w, h = size
    head = EditLog(empty_character("cat")).run([{"op": "sketch", "points": cat_head().tolist(), "view": "front",
                                                 "name": "head", "color": list(FUR)}])
    creature = EditLog(empty_character()).run([creature_ops()[0]])
    creature = EditLog(creature).run(creature_ops()[1:])
    # a stroke across the body (side view: screen x is world −z), the cut-off half moved away
    body = EditLog(empty_character()).run([creature_ops()[0]])
    cut = EditLog(body).run([{"op": "cut_stroke", "points": [[0.05, 0.3], [0.08, 0.9]], "view": "side"}])
    part = next(s[0] for s in cut.shapes() if s[0].endswith("_root"))
    cut = EditLog(cut).run([{"op": "transform", "part": part, "move": [0.0, 0.05, -0.25]}])
    shots = {"model_smooth": (head, Camera(eye=(1.1, 0.5, 2.3), target=(0.0, 0.15, 0.0), aspect=w / h, fov_deg=35)),
             "model_cut": (cut, Camera(eye=(1.7, 0.8, 0.5), target=(0.0, 0.6, 0.1), aspect=w / h, fov_deg=35)),
             "model_surface": (creature, Camera(eye=(1.5, 0.75, 0.9), target=(0.0, 0.5, 0.0), aspect=w / h,
                                                fov_deg=35))}
    for name, (ch, cam) in shots.items():
        img, backend = _still(ch, cam, size)
        path = os.path.join(a.out, f"{name}.png")
        Image.fromarray(img).save(path, optimize=True)
        print(f"wrote {path} ({os.path.getsize(path) / 1e6:.2f} MB, {backend} rendering, "
              f"{ch.skin.vertex_count} vertices)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
