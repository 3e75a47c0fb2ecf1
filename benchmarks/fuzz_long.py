"""A long run of the fuzz harness: many more seeded cases than CI runs, with the
figures by outcome. Not an ``animesh bench`` topic: it takes minutes and needs the test tree
(``tests/support``) of a checkout.

    python -m animesh.benchmarks.fuzz_long [--seeds 1,2,3] [--files 2000] [--args 1000]
        [--workers 2] [--keep DIR] [--json]

Every case runs the real CLI in its own process under ``prlimit --as`` (4 GiB) and a 30 s time
limit; ``ok`` (exit 0) and ``refused`` (exit 2, one line) keep the contract, every other outcome
is a failure, and with ``--keep`` its input files and command line are copied to DIR. Exit
status: 0 when nothing failed, 1 otherwise.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1] / "tests"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="fuzz_long", description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="1,2,3", help="comma-separated campaign seeds (default 1,2,3)")
    p.add_argument("--files", type=int, default=2000, help="mutated-file cases per seed (default 2000)")
    p.add_argument("--args", type=int, default=1000, help="generated command lines per seed (default 1000)")
    p.add_argument("--workers", type=int, default=2, help="cases run at once (default 2)")
    p.add_argument("--keep", default=None, metavar="DIR", help="copy each failure's inputs here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    if not (TESTS / "support" / "fuzz.py").is_file():
        print(f"fuzz_long: needs the test tree of a checkout ({TESTS} not found)", file=sys.stderr)
        return 2
    sys.path.insert(0, str(TESTS))
    from support.fuzz import campaign  # the harness lives with the tests

    runs = {}
    failures = []
    t0 = time.monotonic()
    for seed in (int(s) for s in a.seeds.split(",") if s.strip()):
        def progress(done, total, report, seed=seed):
            if not a.json and done % 250 == 0:
                print(f"seed {seed}: {done}/{total} cases, {dict(report.counts)}", file=sys.stderr, flush=True)
        report = campaign(seed, a.files, a.args, keep_failures=Path(a.keep) if a.keep else None,
                          workers=a.workers, progress=progress)
        runs[seed] = report.summary()
        failures += [dict(f, seed=seed) for f in report.failures]
    total: dict[str, int] = {}
    for s in runs.values():
        for k, v in s["outcomes"].items():
            total[k] = total.get(k, 0) + v
    out = {"cases": sum(s["cases"] for s in runs.values()), "outcomes": total,
           "seconds": round(time.monotonic() - t0, 1), "runs": runs, "failures": failures[:50]}
    if a.json:
        print(json.dumps(out))
    else:
        print(f"{out['cases']} cases in {out['seconds']} s: " + ", ".join(f"{k} {v}" for k, v in sorted(total.items())))
        for seed, s in runs.items():
            print(f"  seed {seed}: {s['cases']} cases, {s['outcomes']}, slowest {s['max_case_seconds']} s, "
                  f"largest {s['max_rss_mb']} MB")
        for f in failures[:50]:
            print(f"FAIL {f['outcome']} (seed {f['seed']}, {f['kind']}): {' '.join(f['argv'])}")
            print("     " + (f["stderr"].strip().splitlines() or [""])[-1][:300])
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
