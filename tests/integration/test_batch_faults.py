"""``animesh batch`` under faults: one of two LocalCluster workers killed while its pair runs
costs a retry and nothing else; Ctrl-C leaves whole outputs, a report of what ran, and a batch
that the same command resumes."""
from __future__ import annotations

import json
import logging
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from animesh.app.batch.plan import STATE_DIR, expand_motions, parse_formats, parse_targets, plan_pairs
from animesh.app.batch.runner import run_batch
from support.batch_library import make_library, npz_digest, reference_replay
from support.paths import WALK

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_a_worker_killed_mid_batch_costs_only_a_retry(tmp_path):
    from distributed import LocalCluster

    lib = make_library(tmp_path / "lib", walk_copies=15, files=("dme_xia_neutral_01_000.bvh",))
    out = tmp_path / "out"
    pairs = plan_pairs(expand_motions([str(lib)]), parse_targets("squid"), str(out), parse_formats("npz,glb"))
    killed, finished = {}, []

    def kill_a_busy_worker(row, client):
        """As soon as a pair finishes while another runs, SIGKILL the worker process running it."""
        finished.append(row["key"])
        if killed:
            return
        running = {w: keys for w, keys in client.call_stack().items() if keys}  # pairs whose code runs now
        if not running:
            return  # between two pairs: try again when the next one finishes
        addr = min(running)
        pid = client.run(os.getpid, workers=[addr])[addr]
        os.kill(pid, signal.SIGKILL)
        killed.update(addr=addr, pid=pid, running=len(running[addr]), finished_before=set(finished))

    # The cluster is the test's own, reached by its address as `--scheduler` would reach it.
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", scheduler_port=0,
                      dashboard_address=None, silence_logs=logging.CRITICAL) as cluster:
        result = run_batch(pairs, out, scheduler=cluster.scheduler_address, on_row=kill_a_busy_worker)
    assert killed and killed["running"] >= 1, "no pair was running on the worker when the test killed it"
    rows = result["rows"]
    assert [r["key"] for r in rows] == [p["key"] for p in pairs]  # every pair once, in order
    assert all(r["status"] == "ok" for r in rows), [(r["key"], r["error"]) for r in rows if r["status"] != "ok"]
    assert not result["meta"]["interrupted"]
    # The killed process finished nothing after it died: the pair it had in hand was run again
    # by another worker process (the restarted one or the other).
    by_dead = {r["key"] for r in rows if r["worker"].endswith(f":{killed['pid']}")}
    assert by_dead <= killed["finished_before"]
    walk_sha = reference_replay(str(WALK), "squid")["poses_sha256"]
    for r in rows:
        npz = out / "squid" / f"{r['motion']}.npz"
        assert npz_digest(npz) == r["poses_sha256"]
        if r["motion"].startswith("cmu/walk"):
            assert r["poses_sha256"] == walk_sha
        assert (out / "squid" / f"{r['motion']}.glb").stat().st_size > 0
    assert not list(out.rglob(".*.tmp"))
    state = json.loads((out / STATE_DIR / "squid" / "cmu" / "walk.json").read_text())
    assert state["row"]["poses_sha256"] == walk_sha


def _start_batch(lib, out, stdout=subprocess.PIPE, stderr=subprocess.PIPE):
    env = dict(os.environ)
    env.pop("ANIMESH_DEBUG", None)
    cmd = [sys.executable, "-m", "animesh.app.cli", "batch", "--motions", str(lib), "--targets", "squid",
           "--out", str(out), "--format", "npz,glb", "--workers", "2"]
    return subprocess.Popen(cmd, cwd=REPO, env=env, stdout=stdout, stderr=stderr, text=True,
                            start_new_session=True)  # its own process group, as a terminal's Ctrl-C finds it


def _pairs_reported(log: Path) -> int:
    """The last ``[k/N]`` progress line the batch wrote to ``log`` (0 before the first)."""
    done = re.findall(r"^\[(\d+)/\d+\] ", log.read_text(errors="replace"), flags=re.M)
    return int(done[-1]) if done else 0


@pytest.mark.slow
def test_ctrl_c_leaves_whole_outputs_a_report_and_a_batch_that_resumes(tmp_path):
    lib = make_library(tmp_path / "lib", walk_copies=39, files=())
    out = tmp_path / "out"
    so_path, se_path = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    with open(so_path, "w") as so_file, open(se_path, "w") as se_file:
        proc = _start_batch(lib, out, stdout=so_file, stderr=se_file)
        deadline = time.monotonic() + 300
        while _pairs_reported(se_path) < 3:
            assert proc.poll() is None, so_path.read_text() + se_path.read_text()
            assert time.monotonic() < deadline, "no 3 pairs reported within 300 s"
            time.sleep(0.05)
        # Freeze the batch (every process of its group) where it is, so that however busy this
        # machine is, the Ctrl-C arrives while pairs remain: no race with the batch's end.
        os.killpg(proc.pid, signal.SIGSTOP)
        reported = _pairs_reported(se_path)
        try:
            assert reported < 40, "every pair was done before the batch could be stopped"
            os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does: every process of the group gets SIGINT
        finally:
            os.killpg(proc.pid, signal.SIGCONT)
        proc.wait(timeout=120)
    so, se = so_path.read_text(), se_path.read_text()
    assert proc.returncode == 130, so + se
    assert "Traceback" not in se, se
    assert "interrupted" in se
    report = json.loads((out / "report.json").read_text())
    assert report["interrupted"] is True and report["pairs"] == 40
    ran = [r for r in report["rows"] if r["status"] == "ok"]
    assert 3 <= len(ran) < 40 and report["not_run"] == 40 - len(ran)
    walk_sha = reference_replay(str(WALK), "squid")["poses_sha256"]
    # Whatever is on disk is whole: every npz loads and holds the walk's poses, every glb ends
    # where its header says; no temporary file is left behind.
    assert not list(out.rglob(".*.tmp"))
    for npz in (out / "squid").rglob("*.npz"):
        assert npz_digest(npz) == walk_sha, npz
    for glb in (out / "squid").rglob("*.glb"):
        data = glb.read_bytes()
        assert data[:4] == b"glTF" and int.from_bytes(data[8:12], "little") == len(data), glb
    for r in ran:
        assert r["poses_sha256"] == walk_sha and all((out / o).is_file() for o in r["outputs"])

    proc = _start_batch(lib, out)
    so, se = proc.communicate(timeout=300)
    assert proc.returncode == 0, so + se
    again = json.loads((out / "report.json").read_text())
    assert again["skipped"] >= len(ran) and again["ok"] + again["skipped"] == 40
    assert {r["key"] for r in again["rows"] if r["status"] == "skipped"} >= {r["key"] for r in ran}
    digests = {npz_digest(p) for p in (out / "squid").rglob("*.npz")}
    assert digests == {walk_sha} and len(list((out / "squid").rglob("*.npz"))) == 40
    assert np.all([r["poses_sha256"] == walk_sha for r in again["rows"]])
