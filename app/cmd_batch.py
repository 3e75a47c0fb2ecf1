"""``animesh batch``: retarget every motion of a library onto every target, on Dask.

    animesh batch --motions GLOB_OR_DIR --targets T1,T2 [--bind-file map.json | --match K]
                  --out DIR [--format npz,glb,bvh] [--scheduler tcp://HOST:8786] [--workers N]
                  [--write-golden golden.json | --check golden.json [--tolerance FRACTION]]

Each (motion, target) pair is one task; outputs go to ``DIR/<target>/<motion>.<ext>``, the
report to ``DIR/report.json`` and ``DIR/report.csv``. Exit status: 0 when every pair is ok (with
``--check``: when nothing differs from the golden file), 1 when a pair failed (with ``--check``:
when something differs), 2 for a bad argument, 130 when interrupted.
"""
from __future__ import annotations

import os
import sys
import tempfile

import hashlib
import json

from animesh.app import argtypes
from animesh.app.batch.plan import expand_motions, load_bind_map, parse_formats, parse_targets, plan_pairs
from animesh.app.batch.report import GoldenCheck, GoldenWriter, check_golden, read_golden, write_report
from animesh.app.batch.runner import Progress, run_batch, scheduler_unreachable
from animesh.app.cmd_match import add_view_arguments, view_settings
from animesh.app.cmd_replay import add_root_motion_argument
from animesh.engine.errors import UserError


def add_arguments(p) -> None:
    p.add_argument("--motions", action="append", required=True, metavar="GLOB_OR_DIR",
                   help="a folder (searched recursively for .bvh, .mcap, .glb, .gltf), a quoted glob, a file, "
                        "FILE.glb#Animation or 'walk' (repeatable)")
    p.add_argument("--targets", required=True, metavar="T1,T2",
                   help="comma-separated targets: built-in scenes (squid) or character files "
                        "(.glb, .gltf, .bvh, .animesh)")
    how = p.add_mutually_exclusive_group()
    how.add_argument("--bind-file", metavar="MAP.json", type=argtypes.input_spec("bindings"),
                     help='bindings per target: {"TARGET": ["SRC=TGT", ...]} or {"TARGET": {"MOTION_PATTERN": [...]}}; '
                          "pairs without an entry use the target's default bindings")
    how.add_argument("--match", type=argtypes.integer(0, 9999), default=None, metavar="K",
                     help="bind the K-th match candidate of each motion's first frame")
    add_view_arguments(p, "with --match: ")
    add_root_motion_argument(p)
    p.add_argument("--out", default=None, metavar="DIR", type=argtypes.output_dir(),
                   help="output folder (with --check it may be left out: a temporary one is used)")
    p.add_argument("--format", default="npz", metavar="npz,glb,bvh",
                   help="outputs per pair (default npz: the poses, as `animesh replay --out` writes them)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask cluster (tcp://HOST:8786) instead of a local one")
    p.add_argument("--workers", type=argtypes.integer(1, 256), default=None, metavar="N",
                   help=f"worker processes of the local cluster (default: one per core, {os.cpu_count()})")
    gold = p.add_mutually_exclusive_group()
    gold.add_argument("--write-golden", metavar="GOLDEN.json", type=argtypes.output_file(".json"),
                      help="write every pair's poses: GOLDEN.json and, beside it, GOLDEN.npz (every tick of "
                           "every joint, compressed)")
    gold.add_argument("--check", metavar="GOLDEN.json", type=argtypes.input_spec("golden"),
                      help="compare every tick of every joint with a golden file (positions, and rotations by "
                           "angle); print the largest move with its joint and tick; exit 1 on a difference")
    p.add_argument("--tolerance", type=argtypes.finite_float(0, 1), default=0.0, metavar="FRACTION",
                   help="with --check: changed poses pass when no joint moved further than FRACTION of the "
                        "target's size (the diagonal of its rest pose's box, about its height for a standing "
                        "figure) and none turned more than FRACTION radians: 1e-4 is 0.01 %% of the size "
                        "(default 0: bit for bit)")
    p.add_argument("--dt", type=argtypes.finite_float(1e-4, 1.0), default=1.0 / 120.0,
                   help="tick length in seconds, 0.0001 to 1 (default 1/120)")
    p.add_argument("--fps", type=argtypes.finite_float(0.01, 1000), default=30.0,
                   help="key rate of .glb and .bvh outputs, 0.01 to 1000 (default 30)")
    p.add_argument("--force", action="store_true", help="run every pair, even those a previous run completed")
    p.add_argument("--quiet", action="store_true", help="no progress, only the summary")


def _check_args(args) -> None:
    if args.dt <= 0 or args.dt != args.dt:
        raise UserError(f"--dt {args.dt}: must be a positive number of seconds")
    if args.fps <= 0 or args.fps != args.fps:
        raise UserError(f"--fps {args.fps}: must be positive")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers {args.workers}: must be at least 1")
    if args.workers is not None and args.scheduler:
        raise UserError("--workers sizes the local cluster; an existing cluster (--scheduler) has its own workers")
    if args.tolerance < 0 or args.tolerance != args.tolerance:
        raise UserError(f"--tolerance {args.tolerance}: must be zero or a positive fraction of the target's size")
    if args.tolerance and not args.check:
        raise UserError("--tolerance applies to --check")
    if args.match is not None and args.match < 0:
        raise UserError(f"--match {args.match}: must be 0 or more")
    if args.out is None and not args.check:
        raise UserError("--out DIR is needed (only --check may run without one)")
    if args.out is not None and os.path.exists(args.out) and not os.path.isdir(args.out):
        raise UserError(f"--out {args.out}: exists and is not a folder")


def _n(count: int, noun: str) -> str:
    return f"{count} {noun}{'' if count == 1 else 's'}"


def run(args) -> int:
    _check_args(args)
    if args.scheduler and (why := scheduler_unreachable(args.scheduler)):
        raise UserError(f"--scheduler {args.scheduler}: cannot connect: {why}")
    golden = read_golden(args.check) if args.check else None
    motions = expand_motions(args.motions, exclude=args.out)
    targets = parse_targets(args.targets)
    formats = parse_formats(args.format)
    bind_map = load_bind_map(args.bind_file, targets) if args.bind_file else None
    with tempfile.TemporaryDirectory(prefix="animesh-batch-") as scratch:
        out_dir = os.path.abspath(args.out if args.out is not None else scratch)
        os.makedirs(out_dir, exist_ok=True)
        pairs = plan_pairs(motions, targets, out_dir, formats, bind_map, args.match, args.dt, args.fps)
        options = {"root_motion": args.root_motion}
        if args.match is not None:
            options["match_view"] = view_settings(args)
        for pair in pairs:
            # These options change the poses: a resumed run redoes a pair they changed.
            pair.update(options)
            pair["input_sha256"] = hashlib.sha256(
                (pair["input_sha256"] + json.dumps(options, sort_keys=True)).encode()).hexdigest()
        progress = Progress(len(pairs), enabled=not args.quiet)
        progress.write(f"{_n(len(pairs), 'pair')}: {_n(len(motions), 'motion')} × {_n(len(targets), 'target')}"
                       f" → {out_dir}")
        settings = {"dt": args.dt, "fps": args.fps, "match": args.match}
        keeper = (GoldenWriter(args.write_golden, settings) if args.write_golden
                  else GoldenCheck(args.check, golden) if golden is not None else None)
        try:
            result = run_batch(pairs, out_dir, scheduler=args.scheduler, workers=args.workers, force=args.force,
                               progress=progress, on_poses=keeper.add if keeper is not None else None)
        except BaseException:
            if isinstance(keeper, GoldenWriter):
                keeper.abort()
            raise
        rows, meta = result["rows"], result["meta"]
        doc = write_report(out_dir, rows, meta)
        where = f"{out_dir}/report.json" if args.out is not None else "(temporary folder, removed)"
        print(f"{_n(doc['pairs'], 'pair')}: {doc['ok']} ok, {doc['failed']} failed, {doc['skipped']} skipped"
              + (f", {doc['not_run']} not run" if doc["not_run"] else "")
              + f" in {meta['seconds']:.1f} s on {_n(meta['workers'], 'worker')}; report {where}")
        if meta["interrupted"]:
            if isinstance(keeper, GoldenWriter):
                keeper.abort()
            stopped = (f"; {_n(meta['cancelled'], 'task')} cancelled" if meta["cancelled"] else "") + (
                f", {meta['abandoned']} still running on the cluster were abandoned (they write nothing)"
                if meta["abandoned"] else "")
            print(f"interrupted{stopped}: the report lists what was written; run the same command again to resume",
                  file=sys.stderr)
            return 130
        if isinstance(keeper, GoldenWriter):
            keeper.finish(rows)
            print(f"golden file written: {args.write_golden} and {keeper.arrays.name} ({_n(doc['pairs'], 'pair')})")
        if isinstance(keeper, GoldenCheck):
            keeper.close()
            diffs, notes = check_golden(golden, rows, keeper.moves, args.tolerance)
            for line in notes:
                print(f"within tolerance: {line}")
            for line in diffs:
                print(f"changed: {line}")
            verdict = f"{_n(len(diffs), 'pair')} differ{'s' if len(diffs) == 1 else ''}" if diffs else "no difference"
            print(f"check against {args.check}: {verdict}")
            return 1 if diffs else 0
        return 1 if doc["failed"] else 0
