"""Modeling budget (DESIGN §6): a 200-point stroke to a rigged part — mesh, skeleton
and skin weights — in < 100 ms, so sketching feels live. Measured on a branching stroke (a
five-armed star) and a bending one (a crescent), each drawn with 200 points, with the time per
stage; and the ``sketch`` edit op that merges a part onto a body (the part, the boolean union of
the skins and the seam's weights).

    python -m animesh.benchmarks.bench_model
"""
from __future__ import annotations

import time

import numpy as np

from animesh.systems.editing.log import EditLog
from animesh.systems.modeling.part import sketch_part


def star(n: int = 200) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.c_[np.cos(t), np.sin(t)] * (0.55 + 0.45 * np.cos(5 * t))[:, None]


def crescent(n: int = 200) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n // 2)
    ang = np.pi * (0.15 + 0.7 * s)
    half = 0.12 * np.sin(np.pi * s) ** 0.6 + 0.01
    c = np.c_[np.cos(ang), np.sin(ang)]
    return np.concatenate([c * (1 + half)[:, None], (c * (1 - half)[:, None])[::-1]])


def _times_ms(fn, reps):
    fn()                                    # imports and first-call caches out of the figures
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return np.array(ts)


def _figures(ts) -> dict:
    return {"p50": round(float(np.median(ts)), 2), "p99": round(float(np.percentile(ts, 99)), 2)}


def run(quick: bool = True) -> dict:
    reps = 10 if quick else 60
    out: dict = {}
    for name, stroke in (("star", star()), ("crescent", crescent())):
        parts = []
        ts = _times_ms(lambda: parts.append(sketch_part(stroke)), reps)
        p = parts[-1]
        stages = {k: round(1e3 * float(np.median([q.seconds[k] for q in parts[1:]])), 2)
                  for k in ("stroke", "axis", "inflate", "rig")}
        out[f"model_200pt_{name}_ms"] = {**_figures(ts), "stages_p50": stages,
                                         "vertices": int(p.character.skin.vertex_count),
                                         "joints": int(p.character.skeleton.joint_count)}
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    body = sketch_part(np.c_[0.45 * np.cos(t), 0.16 * np.sin(t) + 0.6], view="side", name="body").character
    a = np.pi * np.linspace(0, 1, 100)          # a leg: the top's half circle, then the foot's
    leg = np.concatenate([np.c_[0.28 + 0.05 * np.cos(a), 0.62 + 0.05 * np.sin(a)],
                          np.c_[0.30 - 0.05 * np.cos(a), 0.12 - 0.05 * np.sin(a)]])
    op = {"op": "sketch", "points": leg.tolist(), "view": "side", "depth": -0.08, "onto": "nearest", "name": "leg"}
    ts = _times_ms(lambda: EditLog(body).run([op]), max(3, reps // 2))
    out["sketch_op_merge_200pt_ms"] = _figures(ts)
    out["model_budget_ms"] = 100.0
    return out


if __name__ == "__main__":
    import json
    print(json.dumps(run(True), indent=1))
