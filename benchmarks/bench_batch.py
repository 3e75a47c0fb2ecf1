"""``animesh batch`` on Dask: pairs per second of a plain loop in this process, of 1 and of 2
local workers, and their ratios, all in one run; the per-pair overhead of Dask against the loop
(and the round trip of a task that does nothing); how many files each worker loaded (each target
and motion once); the first pair's cost on a fresh worker (imports, numba's cache, the target's
first build) with how many pairs amortise it. The load average is printed with the figures: on
a shared machine the 2-worker figure says as much about the neighbours as about Dask.

Every variant does what ``animesh batch`` does for a pair: the task computes it and writes its
npz into the batch's staging folder, the client renames it into place and writes the state file,
and the future is released (the plain loop computes and writes in this process).
Throughput is steady state: each worker's first pair (and the loop's) is timed apart. The CPU
share of a pair (CPU time over wall time) tells whether the workers had their cores.

Opt-in (``animesh bench --only batch``): it starts three local clusters, 30-60 s here.
Each pair is the built-in CMU walk (a fresh copy of the file per pair) onto the squid, npz out.
A bigger machine: start a cluster by hand (docs/batch.md) and time ``animesh batch --scheduler``.
"""
from __future__ import annotations

import contextlib
import logging
import os
import shutil
import statistics
from collections import Counter
import tempfile
import time
from pathlib import Path

import numpy as np

from animesh.app.batch.plan import expand_motions, parse_targets, plan_pairs
from animesh.app.batch.outputs import staging, write_pair
from animesh.app.batch.runner import Progress, dask_client, run_on
from animesh.app.batch.task import files_loaded, run_pair, warm_process
from animesh.scenes.loaders import builtin_walk_path

NOOP_TASKS = 200
ROUNDS = 4


def _pairs(root: Path, n: int, tag: str) -> list[dict]:
    lib = root / f"lib_{tag}"
    lib.mkdir()
    for i in range(n):
        shutil.copy(builtin_walk_path(), lib / f"walk_{i:03d}.bvh")
    return plan_pairs(expand_motions([str(lib)]), parse_targets("squid"), str(root / f"out_{tag}"), ["npz"])


def _p99(xs) -> float:
    return float(np.percentile(xs, 99)) if xs else float("nan")


def _start(stack, workers: int, preload: bool = True):
    """A local cluster of ``workers`` processes, as ``animesh batch`` starts one (``preload``), or
    bare workers, as on a remote cluster started without ``--preload animesh.app.batch.task``.
    Returns (client, seconds to start)."""
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    if preload:
        client, _ = stack.enter_context(dask_client(None, workers))
    else:
        cluster = stack.enter_context(LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", scheduler_port=0,
            dashboard_address=None, silence_logs=logging.CRITICAL))
        client = stack.enter_context(Client(cluster))
    client.wait_for_workers(workers)
    return client, time.perf_counter() - t0


def _firsts(client, pairs) -> tuple[list[dict], float, list[dict]]:
    """One pair on each worker (its first: the target is built there); returns (their rows,
    the seconds from submit to the last written, the pairs left)."""
    addresses = sorted(client.scheduler_info()["workers"])
    t0 = time.perf_counter()
    with staging(pairs[0]["out_dir"]) as stage:
        firsts = [dict(p, stage=stage) for p in pairs[:len(addresses)]]
        futures = [client.submit(run_pair, p, pure=False, workers=[a]) for p, a in zip(firsts, addresses)]
        rows = [write_pair(p, f.result()) for p, f in zip(firsts, futures)]
    return rows, time.perf_counter() - t0, pairs[len(addresses):]


def _segment(client, pairs) -> tuple[float, float, list[dict]]:
    """(wall seconds, this process's CPU seconds, rows) of ``pairs`` run as `animesh batch` runs
    them: on ``client``'s workers, or (None) one after the other in this process."""
    t0, c0 = time.perf_counter(), time.process_time()
    if client is None:
        rows = [write_pair(p, run_pair(p)) for p in pairs]
    else:
        done: dict = {}
        run_on(client, {"local": True}, pairs, {}, done, Progress(0, enabled=False))
        rows = list(done.values())
    return time.perf_counter() - t0, time.process_time() - c0, rows


def _chunks(xs: list, k: int) -> list[list]:
    step = -(-len(xs) // k)
    return [xs[i:i + step] for i in range(0, len(xs), step)]


def _variant(rows: list[dict], wall: float, cpu: float) -> dict:
    secs = [r["seconds"] for r in rows]
    return {"n": len(rows), "wall": wall, "rows": rows, "median": statistics.median(secs), "p99": _p99(secs),
            "cpu_median": statistics.median(r["cpu_seconds"] for r in rows), "client_cpu": cpu / len(rows),
            "cpu_share": statistics.median(r["cpu_seconds"] / r["seconds"] for r in rows if r["seconds"])}


def run(quick: bool) -> dict:
    """The plain loop, 1 worker and 2 workers take turns, ROUNDS times (a share of the pairs each
    turn), so that a change in the machine's load falls on all three alike."""
    n = 12 if quick else 32
    load_before = os.getloadavg()
    root = Path(tempfile.mkdtemp(prefix="animesh-bench-batch-"))
    try:
        plain_pairs, w1_pairs = _pairs(root, n + 1, "plain"), _pairs(root, n + 1, "w1")
        w2_pairs = _pairs(root, n + 2, "w2")
        with contextlib.ExitStack() as stack:
            c1, start1 = _start(stack, 1)
            c2, start2 = _start(stack, 2)
            warm_process()
            write_pair(plain_pairs[0], run_pair(plain_pairs[0]))  # the loop's first pair, as a worker's
            firsts1, first_latency, rest1 = _firsts(c1, w1_pairs)
            firsts2, _, rest2 = _firsts(c2, w2_pairs)
            totals = {k: [0.0, 0.0, []] for k in ("plain", "w1", "w2")}
            for chunk in zip(_chunks(plain_pairs[1:], ROUNDS), _chunks(rest1, ROUNDS), _chunks(rest2, ROUNDS)):
                for name, client, pairs in zip(totals, (None, c1, c2), chunk):
                    wall, cpu, rows = _segment(client, pairs)
                    totals[name][0] += wall
                    totals[name][1] += cpu
                    totals[name][2] += rows
            plain, one, two = (_variant(rows, wall, cpu) for wall, cpu, rows in totals.values())
            loaded = sorted(c2.run(files_loaded).values())
            t3 = time.perf_counter()  # Dask's own cost per task, with a task that does nothing
            c1.gather([c1.submit(abs, -i, pure=False) for i in range(NOOP_TASKS)])
            noop = (time.perf_counter() - t3) / NOOP_TASKS
        with contextlib.ExitStack() as stack:
            bare, _ = _start(stack, 1, preload=False)
            fresh_rows, fresh_latency, fresh_rest = _firsts(bare, _pairs(root, 4, "fresh"))
            _, _, rows = _segment(bare, fresh_rest)
            fresh = {"firsts": fresh_rows, "first_latency": fresh_latency,
                     "task_median": statistics.median(r["seconds"] for r in rows)}
    finally:
        shutil.rmtree(root, ignore_errors=True)
    one.update(start=start1, first_latency=first_latency, noop=noop, task_median=one["median"],
               task_p99=one["p99"])
    two.update(start=start2, loaded=loaded, firsts=firsts2)
    pps0, pps1, pps2 = plain["n"] / plain["wall"], one["n"] / one["wall"], two["n"] / two["wall"]
    first = fresh["firsts"][0]
    steady = fresh["task_median"]
    # A fresh worker's first pair, from submit to result: unpickling the task imports animesh,
    # numba's cache is loaded, the squid is built once (each later pair copies it).
    extra = fresh["first_latency"] - steady
    load = os.getloadavg()
    return {
        "batch_pairs": n,
        "batch_cores": os.cpu_count(),
        # The machine's load (1, 5, 15 min) as the run began and as it ended: with more than its
        # cores' worth of other work, the workers did not have their cores.
        "batch_load_average_before": [round(x, 2) for x in load_before],
        "batch_load_average_after": [round(x, 2) for x in load],
        "batch_plain_loop_pairs_per_s": round(pps0, 2),
        "batch_plain_pair_median_ms": round(plain["median"] * 1e3, 1),
        "batch_plain_pair_p99_ms": round(plain["p99"] * 1e3, 1),
        "batch_dask_1w_pairs_per_s": round(pps1, 2),
        "batch_dask_2w_pairs_per_s": round(pps2, 2),
        "batch_dask_2w_over_1w": round(pps2 / pps1, 2),
        "batch_dask_1w_over_plain": round(pps1 / pps0, 2),
        # Files each worker loaded (targets and motions) for its pairs: one per distinct file.
        "batch_dask_2w_files_loaded_per_worker": two["loaded"],
        "batch_dask_2w_pairs_per_worker": sorted(Counter(r["worker"] for r in two["rows"] + two["firsts"]).values()),
        # CPU seconds of one pair (median): the same work in the loop and on a worker; what the
        # client spends per pair (taking the result, renaming the npz, writing the state) is the
        # last figure.
        "batch_plain_pair_cpu_ms": round(plain["cpu_median"] * 1e3, 1),
        "batch_dask_1w_pair_cpu_ms": round(one["cpu_median"] * 1e3, 1),
        "batch_dask_2w_pair_cpu_ms": round(two["cpu_median"] * 1e3, 1),
        "batch_dask_client_cpu_per_pair_ms": round(one["client_cpu"] * 1e3, 1),
        "batch_plain_cpu_share": round(plain["cpu_share"], 2),
        # CPU time over wall time of a pair on a worker: about 1 (more with numba's threads)
        # when each worker had its cores; well under 1 means other work held them.
        "batch_dask_1w_cpu_share": round(one["cpu_share"], 2),
        "batch_dask_2w_cpu_share": round(two["cpu_share"], 2),
        "batch_dask_pair_median_ms": round(one["task_median"] * 1e3, 1),
        "batch_dask_pair_p99_ms": round(one["task_p99"] * 1e3, 1),
        # Per pair, what one Dask worker adds to the same pairs in a loop here: scheduling,
        # serialisation, the round trips (not the cluster's start: that is below).
        "batch_dask_overhead_per_pair_ms": round((1 / pps1 - 1 / pps0) * 1e3, 1),
        "batch_dask_noop_task_ms": round(one["noop"] * 1e3, 2),
        "batch_cluster_start_1w_s": round(one["start"], 2),
        "batch_cluster_start_2w_s": round(two["start"], 2),
        "batch_first_pair_preloaded_worker_s": round(one["first_latency"], 3),
        "batch_first_pair_fresh_worker_s": round(fresh["first_latency"], 3),
        "batch_first_pair_numba_cache_s": round(first["setup_seconds"], 3),
        "batch_first_pair_kernels_compiled": first["kernels_compiled"],
        "batch_first_pair_own_s": round(first["seconds"], 3),
        "batch_steady_pair_s": round(steady, 3),
        "batch_first_pair_extra_s": round(extra, 3),
        # Pairs per worker after which the first pair's extra cost is under 10 % of the worker's time.
        "batch_pairs_to_amortise_10pct": int(np.ceil(extra / (0.1 * steady))) if steady > 0 else None,
    }
