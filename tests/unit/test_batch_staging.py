"""A batch's outputs through its staging folder, in this process: a worker that sees the folder
writes each output there and returns no bytes, the client's rename puts it in place with the
same bytes a written copy would have; a worker that sees another folder of the same name, or a
task that finishes after its batch ended, puts nothing in the output folder; a killed batch's
staging folder is removed by the next batch, a running one's never."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest

from animesh.app.batch.outputs import (REMOVING_PREFIX, STAGE_PREFIX, remove_stale_staging, staging, stored_poses,
                                        write_pair)
from animesh.app.batch.plan import STATE_DIR, completed_state, expand_motions, output_path, parse_targets, plan_pairs
from animesh.app.batch.task import run_pair
from support.batch_library import npz_digest, reference_replay
from support.paths import DATA, WALK


def _pair(tmp_path, motion=WALK, formats=("npz", "bvh")):
    (pair,) = plan_pairs(expand_motions([str(motion)]), parse_targets("squid"), str(tmp_path / "out"), list(formats))
    return pair


def _files_in(folder) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if p.is_file())


def test_a_staged_pair_lands_whole_with_the_bytes_a_written_copy_has(tmp_path):
    pair = _pair(tmp_path)
    out = tmp_path / "out"
    with staging(out) as stage:
        result = run_pair(dict(pair, stage=stage, keep_poses=True))
        assert result["row"]["status"] == "ok", result["row"]["error"]
        assert result["files"] == {} and sorted(result["staged"]) == ["bvh", "npz"]
        assert result["poses"] is None  # the client reads them from the npz instead of receiving them
        assert not output_path(pair, "npz").exists()  # staged is not in place
        row = write_pair(pair, result)
        assert _files_in(tmp_path / "out" / STATE_DIR / os.path.basename(stage["dir"])) == ["owner", "token"]
    assert not os.path.exists(stage["dir"])
    ref = reference_replay(str(WALK), "squid")
    assert npz_digest(output_path(pair, "npz")) == ref["poses_sha256"] == row["poses_sha256"]
    poses = stored_poses(pair)
    assert abs(poses["world_positions"] - ref["world_positions"]).max() == 0.0
    assert completed_state(pair)["row"]["outputs"] == row["outputs"]

    copy = _pair(tmp_path / "copy")  # the same pair without a staging folder: its bytes go to the client
    copied = run_pair(copy)
    assert copied["staged"] == {} and sorted(copied["files"]) == ["bvh", "npz"]
    write_pair(copy, copied)
    for fmt in ("npz", "bvh"):
        placed, written = output_path(pair, fmt), output_path(copy, fmt)
        assert placed.read_bytes() == written.read_bytes()
        assert placed.stat().st_mode & 0o777 == written.stat().st_mode & 0o777  # not mkstemp's 0600


def test_a_folder_of_the_same_name_on_another_machine_is_not_written_into(tmp_path):
    pair = _pair(tmp_path, formats=("npz",))
    with staging(tmp_path / "out") as stage:
        elsewhere = dict(stage, token="0" * 16)  # what a worker whose folder has another token sees
        result = run_pair(dict(pair, stage=elsewhere))
        assert result["staged"] == {} and list(result["files"]) == ["npz"]
        assert _files_in(tmp_path / "out" / STATE_DIR) == ["owner", "token"]


def test_a_task_that_finishes_after_its_batch_ended_leaves_nothing(tmp_path):
    pair = _pair(tmp_path)
    with staging(tmp_path / "out") as stage:
        pass
    result = run_pair(dict(pair, stage=stage))  # a task an existing cluster ran on after Ctrl-C
    assert result["row"]["status"] == "ok" and result["staged"] == {}
    assert not (tmp_path / "out").exists() or _files_in(tmp_path / "out") == []


def test_a_failed_pair_stages_nothing(tmp_path):
    motion = tmp_path / "broken.bvh"
    shutil.copy(DATA / "dme_xia_neutral_01_000.bvh", motion)
    motion.write_text(motion.read_text()[:300])
    pair = _pair(tmp_path, motion)
    with staging(tmp_path / "out") as stage:
        result = run_pair(dict(pair, stage=stage))
        assert result["row"]["status"] == "failed" and result["staged"] == {}
        assert write_pair(pair, result)["outputs"] == []
        assert _files_in(tmp_path / "out") == ["owner", "token"]


def test_the_next_batch_removes_a_killed_batchs_staging_folder_and_never_a_running_ones(tmp_path):
    out = tmp_path / "out"
    code = ("import sys, os; from animesh.app.batch.outputs import staging\n"
            "cm = staging(sys.argv[1]); stage = cm.__enter__()\n"
            "open(os.path.join(stage['dir'], '.npz.half.tmp'), 'wb').write(b'PK')\n"
            "print(stage['dir']); os._exit(0)  # killed: the folder is never removed\n")
    killed = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True, check=True)
    left = killed.stdout.strip()
    assert os.path.isdir(left)
    with staging(out) as running:
        assert remove_stale_staging(out) == 1
        assert not os.path.exists(left) and os.path.isdir(running["dir"])


def test_a_staging_folder_is_renamed_before_it_is_removed_and_a_half_removed_one_is_swept(tmp_path, monkeypatch):
    out = tmp_path / "out"
    removed = []
    rmtree = shutil.rmtree
    monkeypatch.setattr(shutil, "rmtree", lambda path, *a, **k: (removed.append(os.path.basename(path)),
                                                                  rmtree(path, *a, **k)))
    with staging(out) as stage:
        late = stage["dir"]
    # Renamed first: a task still running names the folder by its old path, so from then on
    # it cannot create a file there while the removal lists and deletes what the folder holds.
    assert removed == [REMOVING_PREFIX + os.path.basename(late)]
    with pytest.raises(FileNotFoundError):
        open(os.path.join(late, ".npz.late.tmp"), "wb")
    assert not list((out / STATE_DIR).iterdir())
    # A client killed while removing leaves the renamed folder: the next batch sweeps it.
    half = out / STATE_DIR / f"{REMOVING_PREFIX}{STAGE_PREFIX}0123456789abcdef"
    half.mkdir(parents=True)
    (half / ".npz.half.tmp").write_bytes(b"PK")
    assert remove_stale_staging(out) == 1 and not half.exists()
