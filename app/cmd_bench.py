"""``animesh bench``: the speed budgets, measured in one run (never pass/fail)."""
from __future__ import annotations

import importlib
import json
import sys
import time

from animesh.app import argtypes

TOPICS = ("bench_core", "bench_render", "bench_match", "bench_edit", "bench_ingest", "bench_io", "bench_session",
          "bench_model", "bench_studio", "bench_batch", "bench_kiosk", "bench_audience")
OPT_IN = ("bench_batch",)  # slow (it starts clusters): runs only when --only names it


def add_arguments(p) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.add_argument("--only", default=None, type=argtypes.one_of_list(t[6:] for t in TOPICS),
                   help="comma-separated topics: " + ",".join(t[6:] for t in TOPICS)
                   + " (" + ",".join(t[6:] for t in OPT_IN) + " only when named)")


def run(args) -> int:
    want = None if not args.only else {f"bench_{t.strip()}" for t in args.only.split(",")}
    out: dict = {}
    errors = {}
    for topic in TOPICS:
        if (want is None and topic in OPT_IN) or (want is not None and topic not in want):
            continue
        t0 = time.perf_counter()
        mod = importlib.import_module(f"animesh.benchmarks.{topic}")
        try:
            out.update(mod.run(quick=args.quick))
        except Exception as e:  # a benchmark that breaks is reported, the others still run
            errors[topic] = f"{type(e).__name__}: {e}".splitlines()[0]
        if not args.json:
            print(f"[{topic} took {time.perf_counter() - t0:.1f} s]", file=sys.stderr)
    if errors:
        out["errors"] = errors
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    return 0
