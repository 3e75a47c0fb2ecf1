"""``animesh batch`` on Dask: pairs per second with 1 and 2 local workers and their
ratio, the per-pair overhead of Dask against a plain loop over the same pairs in this process
(and the round trip of a task that does nothing), and the first pair's cost on a fresh worker
(imports, numba's cache, the target's first build) with how many pairs amortise it.

Throughput is steady state: each worker's first pair (and the loop's) is timed apart. The CPU
share of a pair (CPU time over wall time) tells whether the workers had their cores: on a busy
machine the 2-worker figure says more about the neighbours than about Dask.

Opt-in (``animesh bench --only batch``): it starts three local clusters, 20-40 s here.
Each pair is the built-in CMU walk (a fresh copy of the file per pair) onto the squid, npz out.
"""
from __future__ import annotations

import contextlib
import logging
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from animesh.app.batch.plan import expand_motions, parse_targets, plan_pairs
from animesh.app.batch.runner import dask_client
from animesh.app.batch.task import run_pair, warm_process
from animesh.scenes.loaders import builtin_walk_path

NOOP_TASKS = 200


def _pairs(root: Path, n: int, tag: str) -> list[dict]:
    lib = root / f"lib_{tag}"
    lib.mkdir()
    for i in range(n):
        shutil.copy(builtin_walk_path(), lib / f"walk_{i:03d}.bvh")
    return plan_pairs(expand_motions([str(lib)]), parse_targets("squid"), str(root / f"out_{tag}"), ["npz"])


def _p99(xs) -> float:
    return float(np.percentile(xs, 99)) if xs else float("nan")


def _plain_loop(pairs) -> dict:
    """The same pairs one after the other in this process; the first builds the target, as
    each worker's first does, and is timed apart."""
    warm_process()
    run_pair(pairs[0])
    t0 = time.perf_counter()
    rows = [run_pair(p)["row"] for p in pairs[1:]]
    secs = [r["seconds"] for r in rows]
    return {"wall": time.perf_counter() - t0, "n": len(rows), "median": statistics.median(secs), "p99": _p99(secs)}


def _on_dask(pairs, workers: int, preload: bool = True) -> dict:
    """Start a local cluster; run one pair on each worker (its first: the target is built
    there), then time the others from the first submit to the last result. Without ``preload``
    the workers start bare, as on a remote cluster started without ``--preload
    animesh.app.batch.task``: the first pair's latency then includes the imports and numba's cache."""
    from distributed import Client, LocalCluster, as_completed

    with contextlib.ExitStack() as stack:
        t0 = time.perf_counter()
        if preload:
            client, _ = stack.enter_context(dask_client(None, workers))
        else:
            cluster = stack.enter_context(LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", scheduler_port=0,
                dashboard_address=None, silence_logs=logging.CRITICAL))
            client = stack.enter_context(Client(cluster))
        client.wait_for_workers(workers)
        started = time.perf_counter() - t0
        addresses = sorted(client.scheduler_info()["workers"])
        t1 = time.perf_counter()
        firsts = [f.result()["row"] for f in
                  [client.submit(run_pair, p, pure=False, workers=[a]) for p, a in zip(pairs, addresses)]]
        first_latency = time.perf_counter() - t1
        rest = pairs[len(addresses):]
        t2 = time.perf_counter()
        rows = [f.result()["row"] for f in as_completed([client.submit(run_pair, p, pure=False) for p in rest])]
        wall = time.perf_counter() - t2
        t3 = time.perf_counter()  # Dask's own cost per task, with a task that does nothing
        client.gather([client.submit(abs, -i, pure=False) for i in range(NOOP_TASKS)])
        noop = (time.perf_counter() - t3) / NOOP_TASKS
    secs = [r["seconds"] for r in rows]
    return {"start": started, "wall": wall, "n": len(rows), "firsts": firsts, "first_latency": first_latency,
            "noop": noop,
            "rows": rows, "task_median": statistics.median(secs), "task_p99": _p99(secs),
            "cpu_share": statistics.median(r["cpu_seconds"] / r["seconds"] for r in rows if r["seconds"])}


def run(quick: bool) -> dict:
    n = 12 if quick else 32
    root = Path(tempfile.mkdtemp(prefix="animesh-bench-batch-"))
    try:
        plain = _plain_loop(_pairs(root, n + 1, "plain"))
        one = _on_dask(_pairs(root, n + 1, "w1"), 1)
        two = _on_dask(_pairs(root, n + 2, "w2"), 2)
        fresh = _on_dask(_pairs(root, 4, "fresh"), 1, preload=False)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    pps0, pps1, pps2 = plain["n"] / plain["wall"], one["n"] / one["wall"], two["n"] / two["wall"]
    first = fresh["firsts"][0]
    steady = fresh["task_median"]
    # A fresh worker's first pair, from submit to result: unpickling the task imports animesh,
    # numba's cache is loaded, the squid is built once (each later pair copies it).
    extra = fresh["first_latency"] - steady
    return {
        "batch_pairs": n,
        "batch_plain_loop_pairs_per_s": round(pps0, 2),
        "batch_plain_pair_median_ms": round(plain["median"] * 1e3, 1),
        "batch_plain_pair_p99_ms": round(plain["p99"] * 1e3, 1),
        "batch_dask_1w_pairs_per_s": round(pps1, 2),
        "batch_dask_2w_pairs_per_s": round(pps2, 2),
        "batch_dask_2w_over_1w": round(pps2 / pps1, 2),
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
