"""Import / export budgets: import of a 50k-vertex, 60-joint character < 0.5 s;
export of 60 s at 30 fps of a 60-joint character (with its 50k-vertex skin) < 1 s."""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from animesh.components import quat
from animesh.components.character import Character
from animesh.components.skeleton import Skeleton
from animesh.components.skin import Skin
from animesh.scenes.gltf_export import SampledPoses, export_glb
from animesh.scenes.gltf_import import load_gltf


def synthetic_character(joints: int = 60, vertices: int = 50_000, seed: int = 0) -> Character:
    """A branching 60-joint skeleton and a random skin with four influences per vertex."""
    rng = np.random.default_rng(seed)
    parent, path = [-1], [0]
    for i in range(1, joints):
        # Parent on the path to the previous joint keeps the order depth-first.
        path = path[: len(path) - int(rng.integers(0, min(3, len(path))))]
        parent.append(path[-1])
        path.append(i)
    offset = rng.normal(size=(joints, 3)) * 0.1
    rest = quat.normalize(rng.normal(size=(joints, 4)) * 0.2 + [0, 0, 0, 1])
    sk = Skeleton([f"j{i}" for i in range(joints)], parent, offset, rest)
    pos, rot = sk.rest_world()
    ib = np.zeros((joints, 4, 4))
    ib[:, :3, :3] = quat.to_matrix(rot)
    ib[:, :3, 3] = pos
    ib[:, 3, 3] = 1
    ib = np.linalg.inv(ib)
    v = rng.normal(size=(vertices, 3))
    tri = rng.integers(0, vertices, size=(vertices * 2, 3))
    jj = np.stack([rng.choice(joints, 4, replace=joints < 4) for _ in range(64)])[rng.integers(0, 64, vertices)]
    w = rng.random((vertices, 4))
    w /= w.sum(1, keepdims=True)
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    return Character("bench", sk, Skin(v, n, tri, jj, w, ib))


def synthetic_poses(character: Character, seconds: float = 60.0, fps: float = 30.0, seed: int = 1):
    rng = np.random.default_rng(seed)
    sk = character.skeleton
    t = np.arange(int(seconds * fps) + 1) / fps
    axis = rng.normal(size=(sk.joint_count, 3))
    rot = quat.multiply(sk.rest_rotation[None], quat.from_axis_angle(np.broadcast_to(axis, (len(t),) + axis.shape), np.sin(t)[:, None] * 0.8 + np.zeros(sk.joint_count)))
    trans = np.broadcast_to(sk.offset, (len(t), sk.joint_count, 3)).copy()
    trans[:, 0, 0] += np.sin(t)
    return SampledPoses(t, rot, trans)


def run(quick: bool) -> dict:
    reps = 1 if quick else 3
    ch = synthetic_character()
    poses = synthetic_poses(ch)
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "bench.glb"
        export_glb(out, ch, poses, fps=30)  # warm the code paths
        t_exp = []
        for _ in range(reps):
            t0 = time.perf_counter()
            export_glb(out, ch, poses, fps=30)
            t_exp.append(time.perf_counter() - t0)
        rest = Path(d) / "bench_rest.glb"
        export_glb(rest, ch, None)
        t_imp = []
        for _ in range(reps):
            t0 = time.perf_counter()
            load_gltf(rest)
            t_imp.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        a = load_gltf(out)
        t_imp_anim = time.perf_counter() - t0
    return {"io": {"import_50k_s": min(t_imp), "import_50k_with_60s_animation_s": t_imp_anim,
                   "export_60s_30fps_s": min(t_exp), "vertices": a.counts["vertices"], "joints": a.counts["joints"],
                   "budget_import_s": 0.5, "budget_export_s": 1.0}}


if __name__ == "__main__":
    import json
    print(json.dumps(run(quick=False), indent=1))
