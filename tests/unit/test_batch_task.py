"""One batch pair as a worker runs it, in this process: the same poses and bindings as
``animesh replay``, a failed pair that keeps no stale outputs, and the state a resume trusts."""
from __future__ import annotations

import contextlib
import io
import json
import shutil

from animesh.app import cli
from animesh.app.batch.plan import completed_state, expand_motions, parse_targets, plan_pairs, state_path
from animesh.app.batch.outputs import write_pair
from animesh.app.batch.task import run_pair
from support.batch_library import npz_digest
from support.paths import DATA, WALK

FOX = DATA / "gltf" / "Fox.glb"


def _replay_json(*args) -> dict:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli.main(["replay", *map(str, args), "--json"]) == 0
    return json.loads(out.getvalue())


def _pair(tmp_path, motion, target="squid", formats=("npz",), match=None):
    (pair,) = plan_pairs(expand_motions([str(motion)]), parse_targets(str(target)), str(tmp_path / "out"),
                         list(formats), match=match)
    return pair


def test_a_matched_pair_binds_and_poses_as_animesh_replay_match_does(tmp_path):
    pair = _pair(tmp_path, WALK, FOX, match=0)
    row = write_pair(pair, run_pair(pair))  # the worker computes, the client writes
    ref = _replay_json("--stream", WALK, "--target", FOX, "--match", 0)
    assert row["status"] == "ok", row["error"]
    assert row["poses_sha256"] == ref["poses_sha256"]
    assert row["bindings"] == [f"{','.join(b['source'])}={','.join(b['target'])}" for b in ref["bindings"]]
    assert row["ticks"] == ref["ticks"] and row["frames"] == ref["frames"]
    assert npz_digest(tmp_path / "out" / "Fox" / "cmu_12_01_walk.npz") == ref["poses_sha256"]


def test_a_pair_that_fails_now_keeps_no_outputs_of_an_earlier_run(tmp_path):
    motion = tmp_path / "take.bvh"
    shutil.copy(DATA / "dme_xia_neutral_01_000.bvh", motion)
    pair = _pair(tmp_path, motion, formats=("npz", "bvh"))
    first = write_pair(pair, run_pair(pair))
    assert first["status"] == "ok"
    outputs = [tmp_path / "out" / o for o in first["outputs"]]
    assert all(p.is_file() for p in outputs) and len(outputs) == 2

    motion.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 nan-ish\n")  # the take got overwritten
    pair = _pair(tmp_path, motion, formats=("npz", "bvh"))
    row = write_pair(pair, run_pair(pair))
    assert row["status"] == "failed" and "take.bvh" in row["error"] and "\n" not in row["error"]
    assert not any(p.exists() for p in outputs) and not state_path(pair).exists()


def test_the_state_of_a_done_pair_is_what_a_resume_trusts(tmp_path):
    pair = _pair(tmp_path, WALK, formats=("npz",))
    assert completed_state(pair) is None
    row = write_pair(pair, run_pair(pair))
    state = completed_state(pair)
    npz = tmp_path / "out" / "squid" / "cmu_12_01_walk.npz"
    assert state["row"]["poses_sha256"] == row["poses_sha256"] == npz_digest(npz)
    assert state["row"]["ticks"] == row["ticks"] and state["row"]["outputs"] == row["outputs"]
    more = dict(pair, formats=["npz", "glb"])  # asked for a format it has not written: it must run
    assert completed_state(more) is None
    other = dict(pair, input_sha256="0" * 64)  # other inputs: it must run
    assert completed_state(other) is None
