"""Run a batch's pairs on Dask: a LocalCluster of one worker process per core by default, or an
existing cluster given by its scheduler address, with the same task.

Faults stay inside the batch: a pair whose file is broken is a failed row (the task catches it);
a worker that dies mid-pair costs that pair a retry and nothing else: each finished pair's future
is released as soon as its result is written, so the scheduler keeps no result on a worker that
it would compute again when the worker dies (a pair that kills ``allowed-failures`` workers in a
row becomes a failed row). Ctrl-C cancels this batch's queued and running tasks on any cluster
and waits for the running ones to stop (a LocalCluster's workers are stopped; on an existing
cluster, up to :data:`STOP_WAIT_S`, then they are abandoned: only the client puts an output in
its place, and the staging folder the workers write into is gone, so nothing lands after the
command exits), and every pair gets its row ("not-run" for those).
"""
from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import sys
import threading
import time
import urllib.request
import warnings
from pathlib import Path

from animesh.app.batch.outputs import remove_stale_staging, staging, stored_poses, write_pair
from animesh.app.batch.plan import STATE_DIR, completed_state
from animesh.app.batch.task import LOCAL_WORKER_ENV, WarmKernels, run_pair, warm_process
from animesh.engine.errors import UserError

CONNECT_TIMEOUT_S = 15.0
# The runner's own LocalCluster, set up for pairs (an existing cluster keeps its configuration):
# - Dask's housekeeping slowed from its defaults (an event-loop check every 20 ms, the system and
#   memory monitors 2-10 times a second): on a two-core machine they kept the client's process
#   at 8 % of a core and each idle worker at 3 %, CPU the pairs lose; at these intervals, 2 % and
#   0.5 %.
# - No MALLOC_TRIM_THRESHOLD_ in the workers' environment (Dask sets 65536 there to hand freed
#   memory back at once): set at all, it turns off glibc's adaptive mmap threshold, so every
#   large numpy temporary of a pair is a fresh mmap and its page faults, a quarter more CPU per
#   pair. A worker then keeps the memory its largest pair freed, for its next pair.
LOCAL_CLUSTER_CONFIG = {"distributed.admin.tick.interval": "1s",
                        "distributed.admin.system-monitor.interval": "2s",
                        "distributed.worker.memory.monitor-interval": "500ms",
                        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}
STOP_WAIT_S = 10.0  # after Ctrl-C: how long the tasks already running get to stop


def sweep_temporaries(out_dir, target_names) -> int:
    """Remove the hidden ``.NAME.XXXX.tmp`` files that a killed writer leaves (never a complete
    output: those are renamed into place whole) and the staging folders of killed batches.
    Returns how many were removed."""
    removed = remove_stale_staging(out_dir)
    roots = [Path(out_dir) / t for t in target_names] + [Path(out_dir) / STATE_DIR, Path(out_dir)]
    for root in roots:
        if not root.is_dir():
            continue
        files = root.rglob(".*.tmp") if root != Path(out_dir) else root.glob(".*.tmp")
        for f in files:
            with contextlib.suppress(FileNotFoundError):
                f.unlink()
                removed += 1
    return removed


class Progress:
    """A tqdm bar on a terminal; otherwise one plain line per finished pair."""

    def __init__(self, total: int, stream=None, enabled: bool = True):
        self.stream = stream or sys.stderr
        self.total, self.done, self.enabled = total, 0, enabled
        self.bar = None
        if enabled and total and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm
            self.bar = tqdm(total=total, unit="pair", file=self.stream, dynamic_ncols=True)

    def write(self, line: str) -> None:
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.write(line, file=self.stream)
        else:
            print(line, file=self.stream, flush=True)

    def update(self, row: dict) -> None:
        self.done += 1
        if not self.enabled:
            return
        if row["status"] == "skipped":  # counted; the runner says how many in one line
            if self.bar is not None:
                self.bar.update(1)
            return
        if self.bar is not None:
            self.bar.update(1)
            if row["status"] == "failed":
                self.bar.write(f"failed {row['key']}: {row['error']}", file=self.stream)
            return
        what = (f"{row['frames']} frames, {row['seconds']:.2f} s" if row["status"] == "ok" else row["error"])
        print(f"[{self.done}/{self.total}] {row['status']} {row['key']}: {what}", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _not_run_row(pair: dict, status: str = "not-run", error: str | None = None) -> dict:
    return {"key": pair["key"], "target": pair["target_name"], "motion": pair["motion_name"],
            "motion_file": pair["motion"], "target_file": pair["target"], "status": status, "error": error,
            "frames": None, "ticks": None, "duration": None, "poses_sha256": None, "warnings": [],
            "bindings": [], "outputs": [], "seconds": None, "cpu_seconds": None, "setup_seconds": 0.0,
            "kernels_compiled": None,
            "worker": None, "input_sha256": pair["input_sha256"]}


def _dashboard(link: str | None) -> str | None:
    """The dashboard address when Dask's dashboard really runs there (it needs bokeh)."""
    if not link:
        return None
    try:
        with urllib.request.urlopen(link, timeout=2.0) as r:
            body = r.read(2048).decode("utf-8", "replace")
    except OSError:
        return None
    return None if "needs bokeh" in body else link


@contextlib.contextmanager
def _sigint_deferred():
    """Hold Ctrl-C back while Dask starts or stops a cluster (half-started, it could not be
    closed, and the worker processes spawned meanwhile inherit the mask, so they never see it);
    a Ctrl-C pressed meanwhile is raised as soon as this block ends."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def _ctrl_c_held():
    """Hold Ctrl-C back while one pair is written and counted: it is raised as the block ends.
    (A signal mask would not do here: the client's own threads would take the signal.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pressed = []
    old = signal.signal(signal.SIGINT, lambda *_: pressed.append(True))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if pressed:
        raise KeyboardInterrupt


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None):
    """A connected ``distributed.Client``: to ``scheduler`` (``tcp://HOST:8786``), or to a new
    LocalCluster on 127.0.0.1 with ``workers`` processes of one thread (default: one per core).
    Yields (client, {"scheduler", "dashboard", "local"})."""
    import dask
    from distributed import Client, LocalCluster

    quiet = logging.CRITICAL  # a worker that loses the scheduler at shutdown is not news to the user
    cluster = client = None
    try:
        with _sigint_deferred(), warnings.catch_warnings(), dask.config.set(LOCAL_CLUSTER_CONFIG if not scheduler else {}):
            warnings.simplefilter("ignore")
            if scheduler:
                client = _connect(Client, scheduler)
            else:
                cores = os.cpu_count() or 1
                n = workers or cores
                # One task thread per worker; numba's kernels share the cores the worker
                # processes leave (with one per core, none: they would fight the other workers).
                # The preload imports and warms the kernels as each worker starts.
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       scheduler_port=0, dashboard_address="127.0.0.1:0", silence_logs=quiet,
                                       env={"NUMBA_NUM_THREADS": str(max(1, cores // n)), LOCAL_WORKER_ENV: "1"},
                                       preload=["animesh.app.batch.task"])
                client = Client(cluster)
        yield client, {"scheduler": client.scheduler.address, "dashboard": _dashboard(client.dashboard_link),
                       "local": cluster is not None}
    finally:
        logging.getLogger("distributed").setLevel(quiet)  # shutdown chatter is not the user's either
        with _sigint_deferred():
            for closable in (client, cluster):
                if closable is not None:
                    with contextlib.suppress(Exception):
                        closable.close(timeout=10)


def scheduler_unreachable(scheduler: str) -> str | None:
    """Why a tcp:// scheduler address cannot be reached at all (said at once, where Dask's
    client would keep retrying until its timeout), or None."""
    if not scheduler.startswith("tcp://"):
        return None
    host, _, port = scheduler[len("tcp://"):].rstrip("/").rpartition(":")
    if not host or not port.isdigit():
        return f"expected tcp://HOST:PORT, got {scheduler}"
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as e:
        return e.strerror or type(e).__name__
    return None


def _connect(client_class, scheduler: str):
    why = scheduler_unreachable(scheduler)
    if why:
        raise UserError(f"--scheduler {scheduler}: cannot connect: {why}")
    try:
        client = client_class(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as e:
        why = (str(e).splitlines() or [""])[0] or type(e).__name__
        raise UserError(f"--scheduler {scheduler}: cannot connect: {why}") from None
    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
    except (TimeoutError, OSError):
        client.close()
        raise UserError(f"--scheduler {scheduler}: the cluster has no workers") from None
    return client


def _failure_row(pair: dict, exc: BaseException) -> dict:
    name = type(exc).__name__
    if name == "KilledWorker":
        why = "the workers running this pair died repeatedly (out of memory, or a crash in a native library?)"
    else:
        why = f"worker error: {name}: {(str(exc).splitlines() or [''])[0]}"
    return _not_run_row(pair, status="failed", error=why)


def resume(pairs: list[dict], force: bool = False, need_poses: bool = False):
    """Split pairs into (rows and poses of those an earlier run completed with the same inputs,
    pairs to run). With ``need_poses`` a pair whose poses cannot be read back (no npz output)
    runs again."""
    done, poses, todo = {}, {}, []
    for p in pairs:
        state = None if force else completed_state(p)
        kept = stored_poses(p) if state is not None and need_poses else None
        if state is None or (need_poses and kept is None):
            todo.append(p)
        else:
            done[p["key"]] = {**state["row"], "status": "skipped"}
            poses[p["key"]] = kept
    return done, poses, todo


def _running_here(keys: list[str]):
    """A function for ``client.run``: which of ``keys`` a worker still holds (a cancelled task
    stays until its thread returns)."""
    return lambda dask_worker: [k for k in keys if k in dask_worker.state.tasks]


def stop_tasks(client, futures: list, local: bool) -> int:
    """Cancel ``futures`` on the cluster and wait for the running ones to stop; returns how many
    were still running when the wait ended (abandoned: their results are dropped unwritten).
    A LocalCluster's workers stop with the cluster, so only the cancel is needed there."""
    keys = [f.key for f in futures]
    with contextlib.suppress(Exception):
        client.cancel(futures, force=True)
    for f in futures:
        f.release()
    if local or not keys:
        return 0
    deadline = time.monotonic() + STOP_WAIT_S
    left = keys
    try:
        while True:
            held = client.run(_running_here(keys), on_error="ignore") or {}
            left = sorted({k for ks in held.values() if isinstance(ks, list) for k in ks})
            if not left or time.monotonic() > deadline:
                return len(left)
            time.sleep(0.1)  # a poll of the workers' state, not a wait standing in for it
    except KeyboardInterrupt:  # a second Ctrl-C: leave now
        return len(left)
    except Exception:  # noqa: BLE001 (the cluster went away meanwhile: nothing of ours runs there)
        return 0


def run_batch(pairs: list[dict], out_dir, scheduler: str | None = None, workers: int | None = None,
              force: bool = False, progress: Progress | None = None, on_row=None, on_poses=None,
              task=run_pair) -> dict:
    """Run every pair not already done, writing each one's outputs as its result comes back;
    returns {"rows" (in the pairs' order), "meta" (for the report: seconds, workers, scheduler,
    dashboard, interrupted, cancelled, abandoned, ...)}. ``on_poses(pair, row, poses)`` is called
    for every ok or skipped pair with its poses (see :func:`animesh.app.batch.task.run_pair`),
    for a golden file; ``on_row(row, client)`` as each pair is written (the tests' hook)."""
    t0 = time.perf_counter()
    targets = sorted({p["target_name"] for p in pairs})
    swept = sweep_temporaries(out_dir, targets)
    rows, kept, todo = resume(pairs, force, need_poses=on_poses is not None)
    progress = progress or Progress(len(pairs), enabled=False)
    for p in pairs:
        if p["key"] in rows:
            progress.update(rows[p["key"]])
            if on_poses is not None:
                on_poses(p, rows[p["key"]], kept[p["key"]])
    if rows:
        progress.write(f"{len(rows)} pairs done earlier with the same inputs: skipped (--force runs them again)")
    meta = {"scheduler": None, "dashboard": None, "workers": 0, "interrupted": False, "cancelled": 0,
            "abandoned": 0, "temporaries_removed": swept}
    if on_poses is not None:
        todo = [dict(p, keep_poses=True) for p in todo]
    if todo:
        if not scheduler:
            # Compile any kernel missing from numba's cache here, once, before the worker
            # processes start: each of them then loads the cache instead of compiling it again.
            warm_process()
        pending: dict = {}
        try:
            with dask_client(scheduler, workers) as (client, info):
                meta.update(scheduler=info["scheduler"], dashboard=info["dashboard"],
                            workers=len(client.scheduler_info().get("workers", {})))
                if info["dashboard"]:
                    progress.write(f"dask dashboard: {info['dashboard']}")
                try:
                    run_on(client, info, todo, pending, rows, progress, on_row, on_poses, task)
                except KeyboardInterrupt:
                    meta["interrupted"] = True
                    meta["cancelled"] = len(pending)
                    futures = [f for f, _ in pending.values()]
                    pending.clear()
                    meta["abandoned"] = stop_tasks(client, futures, info["local"])
        except KeyboardInterrupt:
            meta["interrupted"] = True
    rows_in_order = [rows.get(p["key"]) or _not_run_row(p) for p in pairs]
    meta["temporaries_removed"] += sweep_temporaries(out_dir, targets)
    meta["seconds"] = round(time.perf_counter() - t0, 3)
    progress.close()
    return {"rows": rows_in_order, "meta": meta}


def run_on(client, info, todo, pending, rows, progress, on_row=None, on_poses=None, task=run_pair) -> None:
    """Submit ``todo`` to ``client`` and take each result as it comes: written (Ctrl-C held back
    meanwhile, so a pair is written whole and counted, or not at all), its future released at
    once, its row put in ``rows`` by key. ``pending`` holds {task key: (future, pair)} of what has
    not come back (what a Ctrl-C cancels). ``info["local"]``: the cluster is the runner's own.
    The workers that see the output folder write the outputs into a staging folder there, which
    is removed (with whatever a cancelled task left in it) before this returns or raises."""
    if not info["local"]:  # the workers of an existing cluster warm their kernels now, not in a pair
        with contextlib.suppress(Exception):
            client.register_plugin(WarmKernels())
    if not todo:
        return
    with staging(todo[0]["out_dir"]) as stage:
        _run_staged(client, [dict(p, stage=stage) for p in todo], pending, rows, progress, on_row, on_poses, task)


def _run_staged(client, todo, pending, rows, progress, on_row, on_poses, task) -> None:
    from distributed import as_completed

    for p in todo:
        fut = client.submit(task, p, pure=False)
        pending[fut.key] = (fut, p)
    done = as_completed([f for f, _ in pending.values()])
    try:
        for fut in done:
            key = fut.key
            if key not in pending:
                continue
            with _ctrl_c_held():
                _, pair = pending.pop(key)
                if fut.status == "finished":
                    result = fut.result()
                else:
                    result = {"row": _failure_row(pair, fut.exception()), "files": {}, "poses": None}
                fut.release()  # the scheduler now forgets the result: a dead worker cannot owe it again
                del fut
                row = write_pair(pair, result)
                rows[pair["key"]] = row
            if on_poses is not None and row["status"] == "ok":
                on_poses(pair, row, stored_poses(pair) if result["poses"] is None else result["poses"])
            del result
            progress.update(row)
            if on_row is not None:
                on_row(row, client)
    finally:
        done.clear()
