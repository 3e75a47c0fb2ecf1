"""The README picture of "from performance to Blender": the three commands a user
runs (retarget the built-in walk onto the squid, edit the project — a tentacle cut and its outer
half grafted onto the mantle's tip, three arms delayed half a stride — export it as GLB), then
the exported file opened again as another tool opens it (our glTF importer: its skinned mesh,
skeleton and animation only, nothing of the project) and rendered by our own renderer. Writes
``docs/img/export_reimported.png`` (8 frames, a 4×2 contact sheet) and prints the commands.

    python -m animesh.benchmarks.make_export_picture [--work out/export] [--out docs/img] [--size 320x240]
"""
from __future__ import annotations

import argparse
import os

import numpy as np

from animesh.app import cli
from animesh.app.gif import contact_sheet, write_png
from animesh.scenes.gltf_import import load_gltf
from animesh.systems.fk import forward_kinematics
from animesh.systems.render.renderer import Camera, Renderer
from animesh.systems.skinning import skin_vertices

HERE = os.path.dirname(os.path.abspath(__file__))
EDITS = os.path.join(HERE, "..", "docs", "export", "edits.json")


def commands(work: str) -> list[list[str]]:
    """The three commands of the README section (retarget, edit, export)."""
    return [["retarget", "--stream", "walk", "--target", "squid", "--out", f"{work}/walk.animesh"],
            ["edit", f"{work}/walk.animesh", "--ops", EDITS, "--out", f"{work}/edited.animesh"],
            ["export", f"{work}/edited.animesh", "--out", f"{work}/edited.glb", "--fps", "30"]]


def reimported_frames(glb: str, count: int = 8, size=(320, 240)):
    """``count`` frames of the GLB's own animation, spread over it, as our importer reads it."""
    asset = load_gltf(glb)
    ch = asset.character
    clip = next(iter(asset.clips.values()))
    keys = np.linspace(0, clip.frame_count - 1, count).round().astype(int)
    wp, wr = forward_kinematics(ch.skeleton, None, clip.local_rotations[keys], clip.local_translations[keys])
    w, h = size
    camera = Camera(eye=(0.0, 0.25, 3.0), target=(0.0, -0.07, 0.0), up=(0, 1, 0), aspect=w / h)
    frames = []
    with Renderer(w, h, headless=True) as r:
        for i in range(len(keys)):
            v, n = skin_vertices(ch.skin, wp[i], wr[i])
            frames.append(r.render(v, n, ch.skin.triangles, np.zeros((0, 3)), np.zeros(0, np.int16), camera,
                                   colors=ch.skin.colors, text=f"t = {clip.times[keys[i]]:.2f} s"))
        backend = r.backend
    return frames, backend, clip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m animesh.benchmarks.make_export_picture",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--work", default=os.path.join("out", "export"))
    ap.add_argument("--out", default=os.path.join("docs", "img"))
    ap.add_argument("--size", default="320x240")
    a = ap.parse_args(argv)
    os.makedirs(a.work, exist_ok=True)
    for argv_ in commands(a.work):
        print("animesh " + " ".join(argv_))
        if cli.main(argv_) != 0:
            return 1
    size = tuple(int(x) for x in a.size.lower().split("x"))
    frames, backend, clip = reimported_frames(f"{a.work}/edited.glb", size=size)
    os.makedirs(a.out, exist_ok=True)
    png = write_png(os.path.join(a.out, "export_reimported.png"), contact_sheet(frames, cols=4))
    print(f"wrote {png} ({os.path.getsize(png) / 1e6:.2f} MB, {backend} rendering) from {clip.duration:.2f} s of "
          f"{a.work}/edited.glb re-imported")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
