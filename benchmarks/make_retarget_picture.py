"""The picture of docs/retargeting.md: the built-in walk retargeted onto the squid with root
motion on (the default), so the squid walks across the floor instead of on the spot; frames of
the project as ``animesh pose`` poses it, rendered offscreen with the project's renderer, the
same camera for every frame. Writes ``docs/img/retarget_walk.png`` (8 frames, a 4×2 sheet),
and ``docs/img/retarget_symmetry.png``: the walk's left leg bound to one squid arm (``arm0``,
its joints drawn), above on its own, below with ``--symmetry --symmetry-phase 0.15``: the
seven other arms follow it, each a little later (a 4×2 sheet); and
``docs/img/retarget_feet.png``: the walk onto a BVH humanoid (tests/data/dme_rest.bvh), the
left foot's path over its longest contact without and with ``--feet`` (skeletons, close on the foot; a 4×2 sheet).

    python -m animesh.benchmarks.make_retarget_picture [--work out/retarget] [--out docs/img] [--size 320x240]
"""
from __future__ import annotations

import argparse
import os

import numpy as np

from animesh.app import cli
from animesh.app.gif import contact_sheet, write_png
from animesh.app.replay import replay_batch, resolve_pairs
from animesh.scenes.loaders import builtin_walk_path, load_stream, load_target
from animesh.scenes.project import open_project
from animesh.systems.render.renderer import Camera, Renderer
from animesh.systems.retarget.feet import LEGS, foot_contacts
from animesh.systems.retarget.chains import pose_at
from animesh.systems.retarget.root_motion import KEY, shift_positions
from animesh.systems.skinning import skin_vertices


ONE_ARM = ("LeftUpLeg,LeftLeg,LeftFoot,LeftToeBase="
           + ",".join(f"arm0_{i}" for i in range(9)))


def commands(work: str) -> list[list[str]]:
    one = ["retarget", "--stream", "walk", "--target", "squid", "--bind", ONE_ARM, "--root-motion", "off"]
    return [["retarget", "--stream", "walk", "--target", "squid", "--out", f"{work}/walk.animesh"],
            one + ["--out", f"{work}/one_arm.animesh"],
            one + ["--symmetry", "--symmetry-phase", "0.15", "--out", f"{work}/symmetry.animesh"]]


def symmetry_frames(project: str, label: str, times, size=(320, 240)):
    """Frames of a squid project at ``times``, seen from the front and below, ``arm0``'s joints drawn."""
    ch, _ = open_project(project)
    wp, wr = pose_at(ch, np.asarray(times, np.float64))
    arm = ch.skeleton.chain([f"arm0_{i}" for i in range(9)])
    w, h = size
    camera = Camera(eye=(0.0, -0.9, 1.6), target=(0.0, -0.3, 0.0), up=(0, 1, 0), aspect=w / h)
    frames = []
    with Renderer(w, h, headless=True) as r:
        for i, t in enumerate(times):
            v, n = skin_vertices(ch.skin, wp[i], wr[i])
            frames.append(r.render(v, n, ch.skin.triangles, wp[i, arm], np.arange(-1, len(arm) - 1, dtype=np.int16),
                                   camera, colors=ch.skin.colors, text=f"{label}  t = {t:.2f} s"))
    return frames


def walk_frames(project: str, count: int = 8, size=(320, 240)):
    """``count`` frames spread over the project's motion, one camera from the side that sees the whole path (the walk heads along +z)."""
    ch, _ = open_project(project)
    end = ch.motion_end()
    times = np.linspace(0.0, end, count)
    wp, wr = pose_at(ch, times)
    wp = shift_positions(ch, times, wp)
    lo, hi = wp.reshape(-1, 3).min(axis=0), wp.reshape(-1, 3).max(axis=0)
    centre = (lo + hi) / 2
    reach = float(np.max(hi - lo))
    w, h = size
    camera = Camera(eye=tuple(centre + np.array([1.0, 0.2, 0.15]) * reach * 1.45), target=tuple(centre),
                    up=(0, 1, 0), aspect=w / h)
    floor_start = wp[0, ch.skeleton.roots()[0]]
    frames = []
    with Renderer(w, h, headless=True) as r:
        for i in range(count):
            v, n = skin_vertices(ch.skin, wp[i], wr[i])
            moved = float(np.linalg.norm((wp[i, ch.skeleton.roots()[0]] - floor_start)[[0, 2]]))
            frames.append(r.render(v, n, ch.skin.triangles, np.zeros((0, 3)), np.zeros(0, np.int16), camera,
                                   colors=ch.skin.colors, text=f"t = {times[i]:.2f} s  root moved {moved:.2f}"))
        backend = r.backend
    return frames, backend, ch.meta.get(KEY, {})


def feet_frames(size=(320, 240)):
    """The walk onto the BVH humanoid without and with --feet, around the left foot's longest
    contact: skeletons from the side, the planted ankle highlighted."""
    target = os.path.join(os.path.dirname(__file__), "..", "tests", "data", "dme_rest.bvh")
    clip = load_stream(str(builtin_walk_path()))
    rows, slides = [], []
    for feet in (False, True):
        ch = load_target(target)
        ch.tracks = list(ch.tracks)
        res, _ = replay_batch(ch, clip, resolve_pairs(ch, clip, []), feet=feet)
        t, wp = res["times"], res["world_positions"]
        on = foot_contacts(clip, LEGS[0], t)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        spans = list(zip(edges[::2], edges[1::2]))
        a, b = max(spans, key=lambda s: s[1] - s[0])
        ankle = ch.skeleton.index("LeftFoot")
        pick = np.linspace(a, b - 1, 4).round().astype(int)
        centre = wp[a, ankle] + np.array([0.0, 1.5, 0.0])  # the same camera for both rows
        w, h = size
        camera = Camera(eye=tuple(centre + np.array([9.0, 0.8, 0.0])), target=tuple(centre), up=(0, 1, 0), aspect=w / h)
        slide = float(np.linalg.norm(wp[a:b, ankle] - wp[a, ankle], axis=1).max())
        slides.append(slide)
        with Renderer(w, h, headless=True) as r:
            for i in pick:
                rows.append(r.render(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32),
                                     wp[i], ch.skeleton.parent, camera, highlight_joints=[ankle],
                                     text=f"{'--feet' if feet else 'no --feet'}  t = {t[i]:.2f} s  ankle moved "
                                          f"{np.linalg.norm(wp[i, ankle] - wp[a, ankle]):.2f}"))
    return rows, slides


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m animesh.benchmarks.make_retarget_picture",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--work", default=os.path.join("out", "retarget"))
    ap.add_argument("--out", default=os.path.join("docs", "img"))
    ap.add_argument("--size", default="320x240")
    a = ap.parse_args(argv)
    os.makedirs(a.work, exist_ok=True)
    for argv_ in commands(a.work):
        print("animesh " + " ".join(argv_))
        if cli.main(argv_) != 0:
            return 1
    size = tuple(int(x) for x in a.size.lower().split("x"))
    frames, backend, rm = walk_frames(f"{a.work}/walk.animesh", size=size)
    os.makedirs(a.out, exist_ok=True)
    png = write_png(os.path.join(a.out, "retarget_walk.png"), contact_sheet(frames, cols=4))
    print(f"wrote {png} ({os.path.getsize(png) / 1e6:.2f} MB, {backend} rendering); root motion "
          f"{rm.get('mode')} × {rm.get('scale', 0):.4g}")
    times = np.linspace(0.4, 1.6, 4)
    sheet = (symmetry_frames(f"{a.work}/one_arm.animesh", "one arm", times, size)
             + symmetry_frames(f"{a.work}/symmetry.animesh", "--symmetry", times, size))
    png = write_png(os.path.join(a.out, "retarget_symmetry.png"), contact_sheet(sheet, cols=4))
    print(f"wrote {png} ({os.path.getsize(png) / 1e6:.2f} MB)")
    sheet, slides = feet_frames(size)
    png = write_png(os.path.join(a.out, "retarget_feet.png"), contact_sheet(sheet, cols=4))
    print(f"wrote {png} ({os.path.getsize(png) / 1e6:.2f} MB); left ankle over its longest contact moves "
          f"{slides[0]:.3g} without --feet, {slides[1]:.3g} with (file units)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
