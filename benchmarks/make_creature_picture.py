"""The README's "A creature from scratch": a body, a head, four legs and a tail sketched
as strokes, inflated, rigged and merged, then the built-in walk bound by matching, written as
``docs/img/creature.gif`` and a contact sheet ``docs/img/creature.png``.

The strokes are drawn in the side view (screen right is −Z: the creature faces +Z, like the
walk's performer) and written as files the command line reads, so the same creature comes from

    animesh model --stroke DIR/body.json --out DIR/body.animesh
    animesh edit DIR/body.animesh --ops DIR/creature_ops.json --out DIR/creature.animesh
    animesh replay --stream walk --target DIR/creature.animesh --match 0 --swing auto --json

and this script runs exactly those steps (in-process), then binds the walk by matching, as
``animesh replay --match K`` does: the performer's legs and spine (two branches down, one up,
seen from the front) match the front legs and the head (match 0) and the back legs and the tail
(match 1); the second match is shifted half a stride later, so the creature trots.

    python -m animesh.benchmarks.make_creature_picture [--out docs/img] [--work out/creature]
"""
from __future__ import annotations

import argparse
import json
import os

import numpy as np

from animesh.app import cli
from animesh.app.gif import write_animation
from animesh.benchmarks.make_edit_picture import render_frames
from animesh.scenes.loaders import load_stream
from animesh.scenes.project import open_project
from animesh.systems.editing.log import EditLog
from animesh.systems.matching.ranking import match_pairs_for_replay
from animesh.systems.render.renderer import Camera
from animesh.systems.retarget.chains import bind_clip_chains

# The performer's legs and spine: from the front, two branches down and one up.
SOURCE_JOINTS = ["Hips", "LHipJoint", "LeftUpLeg", "LeftLeg", "LeftFoot", "RHipJoint", "RightUpLeg", "RightLeg",
                 "RightFoot", "LowerBack", "Spine", "Spine1"]
HALF_STRIDE = 0.55          # seconds: half of the walk's gait cycle
SKIN = (0.93, 0.62, 0.36)
BELLY = (0.98, 0.80, 0.55)
DARK = (0.80, 0.46, 0.28)


def _tube(points, radii, step=0.01) -> np.ndarray:
    """A closed outline around a polyline whose width tapers from point to point: the union of
    discs swept along it (what a person draws around a limb), counter-clockwise."""
    import shapely
    from shapely.geometry import Point

    p = np.asarray(points, np.float64)
    r = np.asarray(radii, np.float64)
    pieces = []
    for a, b, ra, rb in zip(p[:-1], p[1:], r[:-1], r[1:]):
        n = max(2, int(np.linalg.norm(b - a) / step))
        for s in np.linspace(0, 1, n):
            pieces.append(Point(*(a + s * (b - a))).buffer(ra + s * (rb - ra), quad_segs=12))
    shape = shapely.union_all(pieces).simplify(0.002)
    ring = np.asarray(shape.exterior.coords)[:-1]
    return np.round(ring[::-1], 5)


def body_stroke() -> dict:
    t = np.linspace(0, 2 * np.pi, 180, endpoint=False)
    # a bean: rounder at the chest (screen left, the creature's front) than at the hips
    x = 0.44 * np.cos(t)
    y = 0.55 + (0.16 + 0.03 * np.cos(t + np.pi)) * np.sin(t) - 0.03 * np.cos(2 * t) * (np.sin(t) < 0)
    return {"points": np.round(np.c_[x, y], 5).tolist(), "view": "side", "name": "body", "color": list(SKIN)}


def creature_ops() -> list[dict]:
    """The sketch ops that grow the body into the creature."""
    head = _tube([[-0.40, 0.66], [-0.52, 0.80], [-0.62, 0.84]], [0.10, 0.13, 0.11])
    front = _tube([[-0.27, 0.52], [-0.29, 0.30], [-0.25, 0.08]], [0.07, 0.055, 0.05])
    back = _tube([[0.26, 0.52], [0.33, 0.31], [0.27, 0.08]], [0.08, 0.06, 0.05])
    tail = _tube([[0.36, 0.60], [0.58, 0.70], [0.72, 0.88], [0.74, 1.02]], [0.055, 0.04, 0.03, 0.02])
    side = {"view": "side", "onto": "nearest"}
    return [
        {"op": "sketch", "points": head.tolist(), "name": "head", "color": list(SKIN), **side},
        {"op": "sketch", "points": front.tolist(), "depth": -0.1, "name": "front_l", "mirror": "front_r",
         "color": list(DARK), **side},
        {"op": "sketch", "points": back.tolist(), "depth": -0.1, "name": "back_l", "mirror": "back_r",
         "color": list(DARK), **side},
        {"op": "sketch", "points": tail.tolist(), "name": "tail", "color": list(BELLY), **side},
    ]


def write_scripts(work: str) -> tuple[str, str]:
    os.makedirs(work, exist_ok=True)
    body, ops = os.path.join(work, "body.json"), os.path.join(work, "creature_ops.json")
    with open(body, "w", encoding="utf-8") as f:
        json.dump(body_stroke(), f)
    with open(ops, "w", encoding="utf-8") as f:
        json.dump(creature_ops(), f)
    return body, ops


def build(work: str, swing: str = "auto"):
    """The creature project, made by the command line as the README shows; returns the
    Character with the walk bound by matching (``swing``: as ``animesh replay --swing``; auto
    keeps the hind legs' swing in the creature's fore-aft plane)."""
    body, ops = write_scripts(work)
    pb, pc = os.path.join(work, "body.animesh"), os.path.join(work, "creature.animesh")
    for argv in (["model", "--stroke", body, "--out", pb], ["edit", pb, "--ops", ops, "--out", pc]):
        if cli.main(argv) != 0:
            raise SystemExit(f"animesh {' '.join(argv)} failed")
    ch, _ = open_project(pc)
    clip = load_stream("walk")
    matches = [match_pairs_for_replay(clip, ch, k, "stop", source_joints=SOURCE_JOINTS) for k in (0, 1)]
    bind_clip_chains(ch, clip, matches[0] + matches[1], swing=swing)
    log = EditLog(ch)
    for _, target in matches[1]:            # the second part half a stride later: a trot
        log.apply({"op": "time_shift", "part": target[0], "seconds": HALF_STRIDE})
    return log.current, matches


def render(ch, times, size=(360, 270)):
    """Frames of the creature from a three-quarter view, its bound chains drawn over it."""
    w, h = size
    cam = Camera(eye=(2.1, 1.05, 1.6), target=(0.0, 0.45, 0.05), aspect=w / h, fov_deg=32)
    bound = sorted({ch.skeleton.index(n) for c in ch.chains for n in c.target_joints})
    where = {j: i for i, j in enumerate(bound)}
    parents = np.array([where.get(int(ch.skeleton.parent[j]), -1) for j in bound], np.int16)
    return render_frames(ch, times, size, camera=cam, overlay=(np.array(bound, np.int64), parents),
                         overlay_scale=0.4)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m animesh.benchmarks.make_creature_picture",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join("docs", "img"))
    ap.add_argument("--work", default=os.path.join("out", "creature"))
    ap.add_argument("--size", default="360x270")
    ap.add_argument("--fps", type=float, default=15.0)
    ap.add_argument("--seconds", type=float, default=3.0)
    a = ap.parse_args(argv)
    size = tuple(int(x) for x in a.size.lower().split("x"))
    ch, matches = build(a.work)
    for k, pairs in enumerate(matches):
        for s, t in pairs:
            print(f"match {k}: {s[0]}..{s[-1]} drives {t[0]}..{t[-1]}")
    times = np.arange(0.6, 0.6 + a.seconds, 1.0 / a.fps)
    frames, backend = render(ch, times, size)
    gif, png = write_animation(a.out, "creature", frames, a.fps)
    for p in (png, gif):
        print(f"wrote {p} ({os.path.getsize(p) / 1e6:.2f} MB, {backend} rendering)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
