"""``animesh batch`` under faults: one of two LocalCluster workers killed while its pair runs
costs that pair a retry and nothing else (no pair already written runs again); Ctrl-C leaves
whole outputs, a report of what ran, and a batch that the same command resumes."""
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
from animesh.app.batch.task import RUN_LOG_ENV
from support.batch_library import make_library, npz_digest, reference_replay
from support.paths import WALK

REPO = Path(__file__).resolve().parents[2]


def _executions(log: Path) -> list[tuple[str, str, int]]:
    """(what, pair key, pid) per line of the workers' run log: "start" and "end" of each run."""
    out = []
    for line in log.read_text().splitlines():
        what, key, pid = line.split(" ")
        out.append((what, key, int(pid)))
    return out


@pytest.mark.slow
def test_a_worker_killed_mid_batch_reruns_only_what_it_was_running(tmp_path):
    from distributed import LocalCluster

    lib = make_library(tmp_path / "lib", walk_copies=15, files=("dme_xia_neutral_01_000.bvh",))
    out = tmp_path / "out"
    log = tmp_path / "runs.log"
    pairs = plan_pairs(expand_motions([str(lib)]), parse_targets("squid"), str(out), parse_formats("npz,glb"))
    killed, taken = {}, []

    def kill_a_busy_worker(row, client):
        """Once a pair has been written while another runs, SIGKILL the worker process running it."""
        taken.append(row["key"])
        if killed:
            return
        running = {w: keys for w, keys in client.call_stack().items() if keys}  # pairs whose code runs now
        if not running:
            return  # between two pairs: try again when the next one is written
        addr = min(running)
        pid = client.run(os.getpid, workers=[addr])[addr]
        os.kill(pid, signal.SIGKILL)
        killed.update(addr=addr, pid=pid, taken_before=set(taken))

    # The cluster is the test's own, reached by its address as `--scheduler` would reach it; its
    # workers log every run of a pair.
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", scheduler_port=0,
                      dashboard_address=None, silence_logs=logging.CRITICAL, env={RUN_LOG_ENV: str(log)}) as cluster:
        result = run_batch(pairs, out, scheduler=cluster.scheduler_address, on_row=kill_a_busy_worker)
    assert killed, "no pair was running when the test tried to kill a worker"
    rows = result["rows"]
    assert [r["key"] for r in rows] == [p["key"] for p in pairs]  # every pair once, in order
    assert all(r["status"] == "ok" for r in rows), [(r["key"], r["error"]) for r in rows if r["status"] != "ok"]
    assert not result["meta"]["interrupted"]

    runs = _executions(log)
    starts = {}
    for what, key, pid in runs:
        if what == "start":
            starts.setdefault(key, []).append(pid)
    ended_by_dead = {key for what, key, pid in runs if what == "end" and pid == killed["pid"]}
    cut_short = {key for key, pids in starts.items() if killed["pid"] in pids} - ended_by_dead
    assert cut_short, "the killed worker was running no pair"
    # No pair whose result the batch had already taken ran again: each ran exactly once.
    assert killed["taken_before"] and all(len(starts[k]) == 1 for k in killed["taken_before"]), starts
    # What ran twice is what the dead worker had in hand (running, or finished but not yet
    # fetched), never more; and every pair ran.
    again = {k for k, pids in starts.items() if len(pids) > 1}
    assert again >= cut_short and again <= {k for k, pids in starts.items() if killed["pid"] in pids}
    assert not again & killed["taken_before"]
    assert set(starts) == {p["key"] for p in pairs}
    assert sum(len(p) for p in starts.values()) <= len(pairs) + 2  # one worker thread: its pair and one queued

    walk_sha = reference_replay(str(WALK), "squid")["poses_sha256"]
    for r in rows:
        npz = out / "squid" / f"{r['motion']}.npz"
        assert npz_digest(npz) == r["poses_sha256"]
        if r["motion"].startswith("cmu/walk"):
            assert r["poses_sha256"] == walk_sha
        assert (out / "squid" / f"{r['motion']}.glb").stat().st_size > 0
        # The state file a resumed batch trusts says what the report says: same run, same worker.
        state = json.loads((out / STATE_DIR / "squid" / f"{r['motion']}.json").read_text())["row"]
        for field in ("worker", "finished_at", "seconds", "poses_sha256", "outputs"):
            assert state[field] == r[field], (r["key"], field)
        assert r["worker"].endswith(f":{starts[r['key']][-1]}")  # the process that ran it last
    assert not list(out.rglob(".*.tmp"))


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
