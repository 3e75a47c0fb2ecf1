"""``animesh bench``: the speed budgets, measured in one run (never pass/fail).

The command lives here, not in app/: benchmarks sit above app (they drive the app's commands),
so app never imports them. pyproject.toml declares this module as the ``bench`` entry of the
``animesh.commands`` entry-point group, through which ``animesh.app.cli`` finds it; the topics
are registered statically below."""
from __future__ import annotations

import json
import sys
import time

from animesh.app import argtypes
from animesh.benchmarks import (bench_audience, bench_batch, bench_core, bench_edit, bench_ingest, bench_io,
                                bench_kiosk, bench_match, bench_model, bench_render, bench_session, bench_studio)

HELP = "measure the speed budgets"
# topic → module with run(quick: bool) -> dict of figures; in the order they run
TOPICS = {"core": bench_core, "render": bench_render, "match": bench_match, "edit": bench_edit,
          "ingest": bench_ingest, "io": bench_io, "session": bench_session, "model": bench_model,
          "studio": bench_studio, "batch": bench_batch, "kiosk": bench_kiosk, "audience": bench_audience}
OPT_IN = ("batch",)  # slow (it starts clusters): runs only when --only names it


def add_arguments(p) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.add_argument("--only", default=None, type=argtypes.one_of_list(TOPICS),
                   help="comma-separated topics: " + ",".join(TOPICS) + " (" + ",".join(OPT_IN) + " only when named)")


def run(args) -> int:
    want = None if not args.only else {t.strip() for t in args.only.split(",")}
    out: dict = {}
    errors = {}
    for topic, mod in TOPICS.items():
        if (want is None and topic in OPT_IN) or (want is not None and topic not in want):
            continue
        t0 = time.perf_counter()
        try:
            out.update(mod.run(quick=args.quick))
        except Exception as e:  # a benchmark that breaks is reported, the others still run
            errors[f"bench_{topic}"] = f"{type(e).__name__}: {e}".splitlines()[0]
        if not args.json:
            print(f"[bench_{topic} took {time.perf_counter() - t0:.1f} s]", file=sys.stderr)
    if errors:
        out["errors"] = errors
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    return 0
