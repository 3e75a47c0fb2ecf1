"""The batch task in one process, as a worker runs it: each target and motion file is loaded once
however many pairs use it, the cached copies give the same poses as a fresh replay, and the task
writes nothing itself (the client writes what it returns)."""
from __future__ import annotations

import io
import json

import numpy as np

from animesh.app.batch import task
from animesh.app.batch.outputs import write_pair
from animesh.app.batch.plan import STATE_DIR, expand_motions, parse_targets, plan_pairs
from support.batch_library import make_library, npz_digest, reference_replay
from support.paths import DATA

FOX = DATA / "gltf" / "Fox.glb"


def test_a_worker_loads_each_file_once_and_writes_nothing(tmp_path):
    lib = make_library(tmp_path / "lib", files=("bvhpython_test_mocapbank.bvh",))
    out = tmp_path / "out"
    bind = "LeftShoulder,LeftElbow,LeftWrist=b_LeftUpperArm_09,b_LeftForeArm_010,b_LeftHand_011"
    pairs = [dict(p, binds=[bind] if p["target_name"] == "Fox" else None)
             for p in plan_pairs(expand_motions([str(lib / "bvhpython_test_mocapbank.bvh")]),
                                 parse_targets(f"squid,{FOX}"), str(out), ["npz", "bvh"])]
    before = task.files_loaded()
    results = [task.run_pair(p) for p in pairs + pairs]  # every pair twice: all from the cache
    assert task.files_loaded() - before <= 3  # one motion, two targets (fewer if already cached)
    assert not out.exists()  # the task wrote nothing
    for pair, result in zip(pairs + pairs, results):
        assert result["row"]["status"] == "ok", result["row"]["error"]
        ref = reference_replay(pair["motion"], pair["target"], pair["binds"] or ())
        assert result["row"]["poses_sha256"] == ref["poses_sha256"], pair["key"]
        with np.load(io.BytesIO(result["files"]["npz"])) as z:
            np.testing.assert_array_equal(z["world_positions"], ref["world_positions"])
    row = write_pair(pairs[0], results[0])
    assert npz_digest(out / "squid" / "bvhpython_test_mocapbank.npz") == row["poses_sha256"]
    assert (out / "squid" / "bvhpython_test_mocapbank.bvh").read_bytes() == results[0]["files"]["bvh"]
    state = json.loads((out / STATE_DIR / "squid" / "bvhpython_test_mocapbank.json").read_text())
    assert state["row"] == row and row["outputs"] == ["squid/bvhpython_test_mocapbank.npz",
                                                      "squid/bvhpython_test_mocapbank.bvh"]
