"""``animesh batch --scheduler`` on a cluster started by hand, as a studio runs one: a ``dask
scheduler`` and a ``dask worker`` process on 127.0.0.1. Ctrl-C cancels the batch's queued and
running tasks there, nothing lands in the output folder after the command exits, and the report
counts exactly the pairs whose files are on disk."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from animesh.app.batch.plan import STATE_DIR
from support.batch_library import make_library, npz_digest, reference_replay
from support.paths import WALK

REPO = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 120.0


def _spawn(*args, **kw) -> subprocess.Popen:
    env = dict(os.environ)
    env.pop("ANIMESH_DEBUG", None)
    return subprocess.Popen([sys.executable, *args], cwd=REPO, env=env, start_new_session=True, **kw)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


@pytest.fixture
def cluster(tmp_path):
    """A scheduler and one worker process with two task threads, started as a person would
    (``dask scheduler``, ``dask worker ADDRESS``); yields the scheduler's address."""
    info = tmp_path / "scheduler.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [_spawn("-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                    "--scheduler-file", str(info), **quiet)]
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not (info.is_file() and info.stat().st_size):
            assert procs[0].poll() is None, "dask scheduler exited"
            assert time.monotonic() < deadline, "dask scheduler did not start"
            time.sleep(0.05)
        address = json.loads(info.read_text())["address"]
        procs.append(_spawn("-m", "dask", "worker", address, "--nworkers", "1", "--nthreads", "2",
                            "--no-dashboard", "--host", "127.0.0.1", "--preload", "animesh.app.batch.task", **quiet))
        from distributed import Client
        with Client(address, timeout=START_TIMEOUT_S) as client:
            client.wait_for_workers(1, timeout=START_TIMEOUT_S)
        yield address
    finally:
        for p in reversed(procs):
            _stop(p)


def _listing(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file()}


@pytest.mark.slow
def test_ctrl_c_on_an_existing_cluster_stops_the_batch_and_nothing_lands_after_exit(tmp_path, cluster):
    lib = make_library(tmp_path / "lib", walk_copies=23, files=())
    out = tmp_path / "out"
    proc = _spawn("-m", "animesh.app.cli", "batch", "--motions", str(lib), "--targets", "squid", "--out", str(out),
                  "--format", "npz,glb", "--scheduler", cluster,
                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    progressed, lines = threading.Event(), []

    def read_progress():
        for line in proc.stderr:
            lines.append(line)
            if line.startswith("[") and "] ok " in line:  # "[k/24] ok squid/cmu/walk_03: ..."
                done, total = line[1:].split("]")[0].split("/")
                if int(done) < int(total):
                    progressed.set()

    reader = threading.Thread(target=read_progress, daemon=True)
    reader.start()
    try:
        assert progressed.wait(300), "".join(lines)
        os.kill(proc.pid, signal.SIGINT)  # Ctrl-C in the batch's terminal: the cluster is elsewhere
        so = proc.stdout.read()
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(timeout=30)
    se = "".join(lines)
    assert proc.returncode == 130, so + se
    assert "Traceback" not in se and "interrupted" in se, se
    exited = _listing(out)
    # Nothing may appear or change after the exit. A task the batch cancelled takes one pair's
    # time (about a second here) to notice; 3 s of watching covers it without proving a state
    # by sleeping: the folder is compared at every poll.
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        assert _listing(out) == exited
        time.sleep(0.1)

    report = json.loads((out / "report.json").read_text())
    assert report["interrupted"] is True and report["pairs"] == 24
    ok = [r for r in report["rows"] if r["status"] == "ok"]
    assert 1 <= len(ok) < 24 and report["not_run"] == 24 - len(ok) and report["failed"] == 0
    npzs = sorted((out / "squid").rglob("*.npz"))
    glbs = sorted((out / "squid").rglob("*.glb"))
    states = sorted((out / STATE_DIR / "squid").rglob("*.json"))
    assert len(npzs) == len(glbs) == len(states) == len(ok), (len(npzs), len(glbs), len(states), len(ok))
    assert {str(p.relative_to(out)) for p in npzs + glbs} == {o for r in ok for o in r["outputs"]}
    walk_sha = reference_replay(str(WALK), "squid")["poses_sha256"]
    assert {npz_digest(p) for p in npzs} == {walk_sha}
    assert not list(out.rglob(".*.tmp"))
    left = sorted((out / STATE_DIR).glob("staging-*"))
    assert not left, [(p.name, sorted(q.name for q in p.iterdir())) for p in left]  # it went with the batch

    # The cluster holds nothing of the batch: the scheduler forgot its tasks, and the worker
    # runs none of them (the batch waited for the running ones; it says when it abandoned some).
    from distributed import Client
    with Client(cluster, timeout=60) as client:
        assert client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks)) == 0
        # The preload stopped Dask's sampling profiler (a share of every pair's CPU time).
        assert not any(client.run(lambda dask_worker: "profile" in dask_worker.periodic_callbacks).values())
        held = sum(client.run(lambda dask_worker: len(dask_worker.state.tasks)).values())
        assert held <= report["abandoned"], (held, report["abandoned"])
        deadline = time.monotonic() + 120  # an abandoned task ends on its own and its result is dropped
        while held:
            assert time.monotonic() < deadline, "the worker still runs the cancelled batch's tasks"
            time.sleep(0.2)
            held = sum(client.run(lambda dask_worker: len(dask_worker.state.tasks)).values())
    assert _listing(out) == exited
