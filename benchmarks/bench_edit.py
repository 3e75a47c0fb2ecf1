"""Editing budgets: skeletal operations on a 60-bone character with 10 s of motion
(< 1 ms each) and a mesh cut or merge with local re-skinning at 20k vertices (< 200 ms)."""
from __future__ import annotations

import time

import numpy as np

from animesh.components import quat
from animesh.components.character import Character
from animesh.components.motion import MotionTrack
from animesh.components.skeleton import Skeleton
from animesh.components.skin import Skin
from animesh.systems.editing import motion_ops as M
from animesh.systems.editing import skeleton_ops as E
from animesh.systems.editing.log import EditLog
from animesh.systems.retarget.chains import bind_chain


def _character(joints=60, chains=6, seconds=10.0, fps=60):
    rng = np.random.default_rng(0)
    per = joints // chains
    parent = [-1]
    for c in range(chains):
        for k in range(per if c else per - 1):
            parent.append(0 if k == 0 else len(parent) - 1)
    off = rng.normal(size=(joints, 3)) * 0.2 + [0, 0, 0.5]
    ch = Character("bench", Skeleton([f"j{i}" for i in range(joints)], parent, off))
    f = int(seconds * fps) + 1
    for c in range(chains):
        rot = quat.normalize(np.cumsum(rng.normal(size=(f, 6, 4)) * 0.02, axis=0) + [0, 0, 0, 1])
        rot[:, 0] = [0, 0, 0, 1]
        ch.tracks.append(MotionTrack(np.linspace(0, seconds, f), np.linspace(0, 1, 6), np.eye(3), rot))
        first = 1 + c * per - (1 if c else 0) if c else 1
        names = ["j0"] + [f"j{i}" for i in range(first, first + (per if c else per - 1))]
        bind_chain(ch, names, c)
    return ch


def _tube(vertices=20000):
    import trimesh
    n = int(np.sqrt(vertices / 2))
    m = trimesh.creation.capsule(height=3.0, radius=0.3, count=[n, 2 * n])
    m.apply_translation([0, 0, 1.5])
    joints = 7
    off = np.zeros((joints, 3))
    off[1:, 2] = 3.0 / (joints - 1)
    sk = Skeleton([f"b{i}" for i in range(joints)], list(range(-1, joints - 1)), off)
    v = np.asarray(m.vertices, np.float32)
    j = np.zeros((len(v), 4), np.uint16)
    j[:, 0] = np.clip(v[:, 2] / off[1, 2], 0, joints - 2).astype(np.uint16)
    w = np.zeros((len(v), 4), np.float32)
    w[:, 0] = 1
    ib = np.tile(np.eye(4), (joints, 1, 1))
    ib[:, :3, 3] = -sk.rest_world()[0]
    return Character("tube", sk, Skin(v, np.asarray(m.vertex_normals, np.float32), m.faces, j, w, ib))


def _median_ms(fn, reps):
    fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return round(float(np.median(ts)), 3)


def run(quick: bool = True) -> dict:
    reps = 5 if quick else 30
    ch = _character()
    cut = E.Cut(bone="j5", at=0.5, time=3.0).apply(ch)
    ins = E.InsertNode(bone="j5", at=0.5).apply(ch)
    ops = {
        "pose": lambda: E.PoseBone(bone="j5", quat=[0, 0, 0.2, 1]).apply(ch),
        "insert_node": lambda: E.InsertNode(bone="j5", at=0.5).apply(ch),
        "remove_node": lambda: E.RemoveNode(node="j5_mid").apply(ins),
        "cut": lambda: E.Cut(bone="j5", at=0.5, time=3.0).apply(ch),
        "merge": lambda: E.Merge(part="j5_root", onto="j20", time=4.0).apply(cut),
        "copy": lambda: E.CopyPart(part="j11", prefix="c_").apply(ch),
        "paste_motion": lambda: M.PasteMotion(src=["j0", "j1", "j2"], dst=["j11", "j12", "j13", "j14"]).apply(ch),
        "time_shift": lambda: M.TimeShift(part="j11", seconds=0.5).apply(ch),
        "delete": lambda: E.DeletePart(part="j11").apply(ch),
    }
    out = {name: _median_ms(fn, reps) for name, fn in ops.items()}
    log = EditLog(ch)
    log.apply({"op": "cut", "bone": "j5", "at": 0.5, "time": 3.0})

    def undo_redo():
        log.undo()
        log.redo()
    out["undo"] = round(_median_ms(undo_redo, reps) / 2, 3)
    tube = _tube()
    tcut = E.Cut(bone="b3", at=0.5, time=1.0).apply(tube)
    out["mesh_cut_20k"] = _median_ms(lambda: E.Cut(bone="b3", at=0.5, time=1.0).apply(tube), max(3, reps // 2))
    out["mesh_merge_20k"] = _median_ms(lambda: E.Merge(part="b3_root", onto="b1", time=1.0).apply(tcut), max(3, reps // 2))
    return {"edit_ms": out, "edit_mesh_vertices": int(tube.skin.vertex_count)}


if __name__ == "__main__":
    import json
    print(json.dumps(run(True), indent=1))
