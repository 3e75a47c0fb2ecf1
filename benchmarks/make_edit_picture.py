"""The README picture of motion-preserving editing: the squid, animated by the built-in
walk, edited after the fact — one tentacle cut in two and its outer half grafted onto the tip of
the mantle, a copy of the other tentacle grafted onto the middle of the mantle — replaying its
own motion. Writes ``docs/img/edit_squid.png`` (8 frames, a 4×2 contact sheet) and
``docs/img/edit_squid.gif``.

    python -m animesh.benchmarks.make_edit_picture [--out docs/img] [--size 320x240] [--fps 15]
"""
from __future__ import annotations

import argparse
import os

import numpy as np

from animesh.app.gif import write_animation
from animesh.app.replay import motion_duration
from animesh.scenes.loaders import load_stream
from animesh.scenes.squid import build_squid
from animesh.systems.editing.log import EditLog
from animesh.systems.render.renderer import Camera, Renderer
from animesh.systems.retarget.chains import bind_clip_chains, pose_at
from animesh.systems.skinning import skin_vertices

# The edit shown, made at t = 0 where the tentacles are held out (the walk's T-pose), so the
# grafted pieces keep pointing outward there and then swing with the walk.
EDIT_OPS = [
    {"op": "cut", "bone": "tentacle0_5", "at": 0.5, "time": 0.0},
    {"op": "merge", "part": "tentacle0_5_root", "onto": "mantle_tip", "time": 0.0},
    {"op": "copy", "part": "tentacle1_0", "as": "copy_"},
    {"op": "merge", "part": "copy_tentacle1_0", "onto": "mantle_1", "time": 0.0},
]


def edited_squid(vertices: int = 24000):
    """(original, edited) squid Characters: the walk bound as ``animesh retarget`` binds it, then
    :data:`EDIT_OPS` applied through an EditLog."""
    ch = build_squid(vertices)
    bind_clip_chains(ch, load_stream("walk"), ch.default_binds)
    log = EditLog(ch)
    log.run(EDIT_OPS)
    return ch, log.current


def overlay_joints(ch):
    """Joint indices of the bound chains (plus each chain's parent joint) and their parents
    remapped into that subset (-1 outside), for a thin skeleton over the mesh."""
    sk = ch.skeleton
    keep = set()
    for c in ch.chains:
        idx = [sk.index(n) for n in c.target_joints]
        keep.update(idx)
        if sk.parent[idx[0]] >= 0:
            keep.add(int(sk.parent[idx[0]]))
    sel = np.array(sorted(keep), np.int64)
    where = {int(j): i for i, j in enumerate(sel)}
    return sel, np.array([where.get(int(sk.parent[j]), -1) for j in sel], np.int16)


def render_frames(ch, times, size=(320, 240), camera=None, overlay=None, overlay_scale=0.45):
    """(H, W, 3) uint8 frames of ``ch`` posed at ``times``, from ``camera`` (default: the
    squid's own), with the skeleton of ``overlay`` = (joint indices, their parents in that
    subset) (default: :func:`overlay_joints`) drawn over the mesh."""
    w, h = size
    if camera is None:
        cam = ch.meta.get("camera", {})
        camera = Camera(eye=cam.get("eye", (0, 0.25, 3.0)), target=cam.get("target", (0, -0.07, 0)),
                        up=cam.get("up", (0, 1, 0)), aspect=w / h)
    sel, parents = overlay_joints(ch) if overlay is None else overlay
    wp, wr = pose_at(ch, np.asarray(times, np.float64))
    frames = []
    with Renderer(w, h, headless=True, antialias="msaa") as r:
        for i in range(len(times)):
            v, n = skin_vertices(ch.skin, wp[i], wr[i])
            frames.append(r.render(v, n, ch.skin.triangles, wp[i][sel], parents, camera, colors=ch.skin.colors,
                                   overlay_scale=overlay_scale))
        backend = r.backend
    return frames, backend


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m animesh.benchmarks.make_edit_picture", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join("docs", "img"))
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--fps", type=float, default=15.0)
    a = ap.parse_args(argv)
    size = tuple(int(x) for x in a.size.lower().split("x"))
    _, edited = edited_squid()
    dur = motion_duration(edited)
    gif_times = np.arange(0.0, dur, 1.0 / a.fps)
    frames, backend = render_frames(edited, gif_times, size)
    gif, png = write_animation(a.out, "edit_squid", frames, a.fps)
    for p in (png, gif):
        print(f"wrote {p} ({os.path.getsize(p) / 1e6:.2f} MB, {backend} rendering)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
