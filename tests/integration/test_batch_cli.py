"""``animesh batch`` end to end, on a LocalCluster of 2 worker processes: the outputs hold the
poses ``animesh replay`` computes, other tools read the .glb and .bvh, a malformed file is one
failed row, a second run skips what is done, and ``--check`` finds what changed."""
from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from animesh.components import quat
from animesh.scenes.loaders import load_stream, load_target
from animesh.systems.fk import forward_kinematics
from support.batch_library import make_library, npz_digest, reference_replay, truncated_copy
from support.gltf_validator import errors, require_validator, validate
from support.paths import DATA

FOX = DATA / "gltf" / "Fox.glb"
FOX_ARM = "b_LeftUpperArm_09,b_LeftForeArm_010,b_LeftHand_011"
BIND_MAP = {"Fox": {"cmu/*": [f"LeftArm,LeftForeArm,LeftHand={FOX_ARM}"],
                    "dme_*": [f"LeftArm,LeftForeArm,LeftHand={FOX_ARM}"],
                    "*mocapbank": [f"LeftShoulder,LeftElbow,LeftWrist={FOX_ARM}"]}}


def _report(out: Path) -> dict:
    return json.loads((out / "report.json").read_text())


def _rows(out: Path) -> dict:
    return {r["key"]: r for r in _report(out)["rows"]}


@pytest.fixture(scope="module")
def batch_run(tmp_path_factory, run_cli):
    """One batch: 4 real captures + a truncated BVH, onto the squid and the Fox (the Fox bound by
    a bind file), all three formats, 2 workers."""
    root = tmp_path_factory.mktemp("batch")
    lib = make_library(root / "lib")
    truncated_copy(DATA / "dme_rest.bvh", lib / "broken.bvh")
    (root / "map.json").write_text(json.dumps(BIND_MAP))
    out = root / "out"
    rc, so, se = run_cli("batch", "--motions", lib, "--targets", f"squid,{FOX}", "--bind-file", root / "map.json",
                         "--out", out, "--format", "npz,glb,bvh", "--workers", "2", timeout=300)
    return {"root": root, "lib": lib, "out": out, "rc": rc, "stdout": so, "stderr": se}


def test_every_pair_has_a_row_and_a_malformed_file_is_one_failed_row(batch_run):
    assert batch_run["rc"] == 1, batch_run["stderr"]  # a pair failed: the batch finished, and says so
    rows = _rows(batch_run["out"])
    motions = ["bvhpython_test_freebvh", "bvhpython_test_mocapbank", "broken", "cmu/walk", "dme_xia_neutral_01_000"]
    assert sorted(rows) == sorted(f"{t}/{m}" for t in ("squid", "Fox") for m in motions)
    for target in ("squid", "Fox"):
        broken = rows[f"{target}/broken"]
        assert broken["status"] == "failed" and "broken.bvh" in broken["error"] and "\n" not in broken["error"]
        assert broken["outputs"] == [] and not (batch_run["out"] / target / "broken.npz").exists()
    # The Fox has no default bindings, and the Mixamo file has no entry in the bind file.
    assert rows["Fox/bvhpython_test_freebvh"]["status"] == "failed"
    assert "no default bindings" in rows["Fox/bvhpython_test_freebvh"]["error"]
    ok = [r for r in rows.values() if r["status"] == "ok"]
    assert len(ok) == 7
    assert "7 ok, 3 failed" in batch_run["stdout"]
    assert "Traceback" not in batch_run["stderr"]
    with open(batch_run["out"] / "report.csv", newline="") as fh:
        lines = {f"{r['target']}/{r['motion']}": r for r in csv.DictReader(fh)}
    assert set(lines) == set(rows)
    assert lines["squid/cmu/walk"]["poses_sha256"] == rows["squid/cmu/walk"]["poses_sha256"]
    assert lines["squid/broken"]["error"] == rows["squid/broken"]["error"]


def test_outputs_hold_the_poses_that_animesh_replay_computes(batch_run):
    rows, out, lib = _rows(batch_run["out"]), batch_run["out"], batch_run["lib"]
    cases = [("squid/cmu/walk", lib / "cmu" / "walk.bvh", "squid", ()),
             ("squid/bvhpython_test_mocapbank", lib / "bvhpython_test_mocapbank.bvh", "squid", ()),
             ("Fox/bvhpython_test_mocapbank", lib / "bvhpython_test_mocapbank.bvh", str(FOX),
              BIND_MAP["Fox"]["*mocapbank"])]
    for key, motion, target, binds in cases:
        ref = reference_replay(str(motion), target, binds)
        assert rows[key]["poses_sha256"] == ref["poses_sha256"], key
        assert rows[key]["ticks"] == len(ref["times"]) and rows[key]["frames"] == load_stream(str(motion)).frame_count
        npz = out / f"{key}.npz"
        assert npz_digest(npz) == ref["poses_sha256"]
        with np.load(npz) as z:
            np.testing.assert_array_equal(z["world_positions"], ref["world_positions"])


@pytest.mark.parametrize("ext, atol", [("glb", 1e-5), ("bvh", 1e-5)])
def test_glb_and_bvh_outputs_read_back_as_the_same_motion(batch_run, ext, atol):
    """Another reader (our glTF and BVH importers) finds the joints where the npz says, at the
    output's own key times (30 fps)."""
    for key in ("squid/cmu/walk", "Fox/cmu/walk"):
        clip = load_stream(str(batch_run["out"] / f"{key}.{ext}"))
        wp, _ = forward_kinematics(clip.skeleton, None, clip.local_rotations, clip.local_translations)
        with np.load(batch_run["out"] / f"{key}.npz") as z:
            names, times, ref = [str(n) for n in z["joint_names"]], z["times"], z["world_positions"]
        own = list(clip.skeleton.names)
        cols = [own.index(n) for n in names]  # the BVH adds End Sites; every joint of the target is there
        t = clip.times - clip.times[0]
        assert len(t) >= 0.9 * times[-1] * 30
        tick = np.searchsorted(times, t - 1e-4)
        on_tick = np.abs(times[np.minimum(tick, len(times) - 1)] - t) < 1e-4
        assert on_tick.sum() > 0.9 * len(t)
        np.testing.assert_allclose(wp[on_tick][:, cols], ref[tick[on_tick]], atol=atol, err_msg=key)


@require_validator()
def test_glb_outputs_pass_the_khronos_validator(batch_run):
    for key in ("squid/cmu/walk", "Fox/bvhpython_test_mocapbank"):
        assert errors(validate(batch_run["out"] / f"{key}.glb")) == [], key


def test_workers_load_the_kernels_from_the_cache_instead_of_compiling(batch_run):
    rows = _report(batch_run["out"])["rows"]
    firsts = [r for r in rows if r["kernels_compiled"] is not None]
    assert len(firsts) >= 2  # one per worker process (more if a worker was restarted)
    assert all(r["kernels_compiled"] == 0 for r in firsts), [(r["worker"], r["kernels_compiled"]) for r in firsts]
    assert len({r["worker"] for r in rows}) == 2


def test_a_second_run_skips_what_is_done_and_reruns_what_changed(batch_run, run_cli, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(batch_run["out"], out)
    lib = tmp_path / "lib"
    shutil.copytree(batch_run["lib"], lib)
    before = _rows(batch_run["out"])
    args = ["batch", "--motions", lib, "--targets", f"squid,{FOX}", "--bind-file", batch_run["root"] / "map.json",
            "--out", out, "--format", "npz,glb,bvh", "--workers", "2"]
    # The copies have other paths but the same bytes: only the three failed pairs run again.
    rc, so, se = run_cli(*args, timeout=300)
    rows = _rows(out)
    skipped = {k for k, r in rows.items() if r["status"] == "skipped"}
    assert skipped == {k for k, r in before.items() if r["status"] == "ok"}
    assert "7 skipped" in so, so + se
    # A changed capture reruns, for both targets; the others stay skipped.
    walk = lib / "cmu" / "walk.bvh"
    text = walk.read_text().splitlines()
    text[-1] = " ".join(f"{float(v) + 1.0:.4f}" for v in text[-1].split())  # the last frame moves
    walk.write_text("\n".join(text) + "\n")
    rc, so, se = run_cli(*args, timeout=300)
    assert rc == 1, so + se  # the same three pairs still fail
    rows = _rows(out)
    assert rows["squid/cmu/walk"]["status"] == "ok" and rows["Fox/cmu/walk"]["status"] == "ok"
    assert rows["squid/cmu/walk"]["poses_sha256"] != before["squid/cmu/walk"]["poses_sha256"]
    assert npz_digest(out / "squid" / "cmu" / "walk.npz") == rows["squid/cmu/walk"]["poses_sha256"]
    xia = "squid/dme_xia_neutral_01_000"
    assert rows[xia]["status"] == "skipped" and rows[xia]["poses_sha256"] == before[xia]["poses_sha256"]


def _turn_a_leg(src: Path, dst: Path, joint: str, degrees: float, frames: range) -> float:
    """A copy of a BVH with ``joint``'s last rotation channel turned by ``degrees`` in ``frames``;
    returns the file's frame time."""
    lines = src.read_text().splitlines()
    column, channels, current = None, 0, None
    for line in lines:
        words = line.split()
        if words[:1] == ["MOTION"]:
            break
        if words[:1] in (["ROOT"], ["JOINT"]):
            current = words[1]
        if words[:1] == ["CHANNELS"]:
            if current == joint:
                column = channels + int(words[1]) - 1
            channels += int(words[1])
    first = next(i for i, line in enumerate(lines) if line.startswith("Frame Time")) + 1
    for f in frames:
        values = lines[first + f].split()
        assert len(values) == channels
        values[column] = f"{float(values[column]) + degrees:.6f}"
        lines[first + f] = " ".join(values)
    dst.write_text("\n".join(lines) + "\n")
    return float(lines[first - 1].split()[-1])


@pytest.mark.slow
def test_check_sees_a_leg_turned_for_nine_frames_and_names_the_joint_and_tick(run_cli, tmp_path):
    lib = make_library(tmp_path / "lib", files=("dme_xia_neutral_01_000.bvh", "pybvh_bvh_test2.bvh"))
    golden = tmp_path / "golden.json"
    base = ["batch", "--motions", lib, "--targets", "squid", "--workers", "1", "--quiet"]
    rc, so, se = run_cli(*base, "--out", tmp_path / "first", "--write-golden", golden, timeout=300)
    assert rc == 0, se
    assert (tmp_path / "golden.npz").is_file()  # every tick, beside the JSON
    assert set(json.loads(golden.read_text())["pairs"]) == {"squid/cmu/walk", "squid/dme_xia_neutral_01_000",
                                                            "squid/pybvh_bvh_test2"}
    rc, so, se = run_cli(*base, "--check", golden, timeout=300)  # no --out: a temporary folder
    assert rc == 0 and "no difference" in so, so + se

    # 20° on one leg in frames 17-25 of a 327-frame take, and another take goes away.
    take = lib / "dme_xia_neutral_01_000.bvh"
    original = tmp_path / "original.bvh"
    shutil.copy(take, original)
    frame_time = _turn_a_leg(original, take, "LeftUpLeg", 20.0, range(17, 26))
    (lib / "pybvh_bvh_test2.bvh").unlink()
    rc, so, se = run_cli(*base, "--check", golden, "--tolerance", "1e-4", timeout=300)
    assert rc == 1, so + se
    changed = [line for line in so.splitlines() if line.startswith("changed: ")]
    assert len(changed) == 2, so
    assert "changed: squid/pybvh_bvh_test2: in the golden file, not in this run" in changed
    assert "2 pairs differ" in so
    line = next(x for x in changed if x.startswith("changed: squid/dme_xia_neutral_01_000: "))

    # Where the move really is: both takes replayed here, every tick compared.
    before, after = reference_replay(str(original), "squid"), reference_replay(str(take), "squid")
    dist = np.linalg.norm(after["world_positions"] - before["world_positions"], axis=-1)
    tick, joint = np.unravel_index(int(np.argmax(dist)), dist.shape)
    size = load_target("squid").skeleton.size()
    assert dist.max() > 1e-4 * size  # the change is real, and far above the tolerance
    assert f"at {after['joint_names'][joint]} tick {tick}" in line, line
    moved = float(line.split("largest joint move ")[1].split(" units")[0])
    assert moved == pytest.approx(dist.max(), rel=1e-3)
    percent = float(line.split(" units (")[1].split(" %")[0])
    assert percent == pytest.approx(100 * dist.max() / size, rel=1e-2)
    t = after["times"][tick] - after["times"][0]
    assert 16 * frame_time < t < 26 * frame_time  # inside the frames that changed
    turn = np.degrees(quat.angle_between(before["world_rotations"], after["world_rotations"]).max())
    assert float(line.split("largest turn ")[1].split("°")[0]) == pytest.approx(turn, rel=1e-2), line

    # A tolerance above the change passes it, and says by how much it moved.
    shutil.copy(DATA / "pybvh_bvh_test2.bvh", lib / "pybvh_bvh_test2.bvh")
    rc, so, se = run_cli(*base, "--check", golden, "--tolerance", "0.5", timeout=300)
    assert rc == 0, so + se
    assert any(x.startswith("within tolerance: squid/dme_xia_neutral_01_000") and "largest joint move" in x
               for x in so.splitlines()), so


@pytest.mark.parametrize("args, says", [
    (["--targets", "octopus"], "--targets octopus: no such file or built-in scene"),
    (["--targets", "squid", "--format", "fbx"], "'fbx' is not one of"),
    (["--targets", "squid", "--workers", "0"], "--workers: '0': expected a whole number from 1"),
    (["--targets", "squid", "--tolerance", "0.1"], "--tolerance applies to --check"),
    (["--targets", "squid", "--tolerance", "5"], "--tolerance: '5': expected a finite number from 0 to 1"),
    (["--targets", "squid", "--scheduler", "tcp://127.0.0.1:9"], "--scheduler tcp://127.0.0.1:9: cannot connect"),
])
def test_bad_arguments_are_one_line_and_exit_2(run_cli, tmp_path, args, says):
    rc, so, se = run_cli("batch", "--motions", "walk", "--out", tmp_path / "out", *args, timeout=120)
    assert rc == 2 and says in se, se
    assert "report" not in so  # nothing ran
    assert len(se.strip().splitlines()) == 1 and "Traceback" not in se
