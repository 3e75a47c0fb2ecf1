"""``animesh replay``: a stream onto a target, headless and deterministic."""
from __future__ import annotations

import json
import time

import numpy as np

from animesh.app import argtypes
from animesh.app.cmd_match import add_view_arguments, view_options
from animesh.app.replay import (
    poses_digest,
    replay_batch,
    replay_loop,
    resolve_pairs,
    save_poses,
)
from animesh.engine.errors import UserError
from animesh.engine.jit import prepare
from animesh.scenes.loaders import load_stream, load_target, parse_bind
from animesh.systems.matching.ranking import match_pairs_for_replay
from animesh.systems.retarget.root_motion import MODES as ROOT_MOTION_MODES
from animesh.systems.retarget.symmetry import KINDS as SYMMETRY_KINDS


def add_arguments(p) -> None:
    p.add_argument("--stream", type=argtypes.input_spec("stream", argtypes.STREAM_NAMES),
                   help="motion file: .bvh, .mcap recording, FILE.glb#Anim, or 'walk' "
                                    "(optional for a project target that carries its own motion)")
    p.add_argument("--target", required=True, type=argtypes.input_spec("target", argtypes.TARGET_NAMES),
                   help="scene name (squid), .bvh, .glb/.gltf or .animesh")
    p.add_argument("--bind", action="append", default=[], metavar="SRC=TGT", type=argtypes.bind_pair(),
                   help="source chain = target chain, comma-separated joint names root→tip (repeatable)")
    p.add_argument("--match", type=argtypes.integer(0, 9999), default=None, metavar="K",
                   help="bind the K-th match candidate of the stream's first frame instead of --bind")
    p.add_argument("--extend", action="store_true", help="with --match: extend chains along the sub-tree to a leaf")
    p.add_argument("--no-mirror", dest="mirror", action="store_false", default=None,
                   help="with --match: compare the source as the camera sees it, not as in a mirror")
    add_view_arguments(p, "with --match: ")
    p.add_argument("--out", type=argtypes.output_file(), help="write the poses to this .npz")
    p.add_argument("--json", action="store_true", help="print one JSON object of figures")
    p.add_argument("--dt", type=argtypes.finite_float(1e-4, 1.0), default=1.0 / 120.0,
                   help="tick length in seconds, 0.0001 to 1 (default 1/120)")
    p.add_argument("--flip-y", action="store_true",
                   help="flip the y axis of the chain bases (turns the transferred rotations the other way)")
    p.add_argument("--swing", default="view", choices=("view", "body", "auto"), metavar="view|body|auto",
                   help="the frame the chains' rotations are carried in: the view's chain bases (view, the "
                        "default), both bodies' own left-right/up/forward axes, so a walk's legs swing in the "
                        "character's own fore-aft plane whichever way its legs point (body), or body only for "
                        "the chains the view bases would turn sideways (auto: a four-legged creature)")
    p.add_argument("--loop", action="store_true", help="tick by tick through the engine loop instead of one batch")
    add_root_motion_argument(p)
    add_symmetry_arguments(p)
    p.add_argument("--feet", action="store_true",
                   help="hold the target's feet still while the source's feet are in contact (two-bone IK on "
                        "LeftUpLeg, LeftLeg, LeftFoot and the right leg)")


def add_symmetry_arguments(p) -> None:
    """--symmetry [auto|rotation|mirror] and --symmetry-phase SECONDS (replay, retarget)."""
    p.add_argument("--symmetry", nargs="?", const="auto", default=None, choices=SYMMETRY_KINDS,
                   metavar="auto|rotation|mirror",
                   help="the target chains symmetric to a bound one (same joints, bone lengths within 5 %%, "
                        "placed by a rotation about the vertical axis or a mirror) follow its motion in "
                        "their own frame; default auto")
    p.add_argument("--symmetry-phase", type=argtypes.finite_float(-60.0, 60.0), default=0.0, metavar="SECONDS",
                   help="with --symmetry: copy k follows k × SECONDS behind (a wave around the character)")


def add_root_motion_argument(p) -> None:
    """--root-motion off|scale|copy (replay, retarget, export, batch)."""
    p.add_argument("--root-motion", default=None, choices=ROOT_MOTION_MODES, metavar="off|scale|copy",
                   help="the source root's (hips') travel moves the target: copied (copy), scaled by the "
                        "ratio of hip heights (scale), or not at all (off); default copy when the joints are "
                        "driven by name, scale for chains")


def match_pairs(clip, character, k: int, extend: bool, mirror=None, **view):
    """The chain pairs of --match K (``view``: :func:`animesh.app.cmd_match.view_options`)."""
    return match_pairs_for_replay(clip, character, k, "extend" if extend else "stop", mirror=mirror, **view)


def run(args) -> int:
    if args.dt <= 0 or not np.isfinite(args.dt):
        raise UserError(f"--dt {args.dt}: must be a positive number of seconds")
    t_start = time.perf_counter()
    # Compile or load every kernel now (with progress on a terminal), so the timed replay
    # measures only the replay.
    prepare(None, verbose=getattr(args, "verbose", False))
    character = load_target(args.target)
    if args.stream is None:
        if not character.chains:
            raise UserError(f"--stream is needed: target {args.target} carries no motion of its own")
        if args.bind or args.match is not None or args.loop:
            raise UserError("--bind, --match and --loop need a --stream")
    clip = load_stream(args.stream) if args.stream is not None else None
    if clip is None:
        pairs = []
    elif args.match is not None:
        if args.bind:
            raise UserError("give either --bind or --match, not both")
        pairs = match_pairs(clip, character, args.match, args.extend, args.mirror, **view_options(args, character))
    else:
        pairs = resolve_pairs(character, clip, [parse_bind(b) for b in args.bind])
    character.tracks = list(character.tracks)
    if args.symmetry and (args.loop or clip is None):
        raise UserError("--symmetry binds copies of the chains a --stream binds, in one batch: "
                        "give a --stream and leave out --loop")
    if args.symmetry_phase and not args.symmetry:
        raise UserError("--symmetry-phase needs --symmetry")
    if args.feet and (args.loop or clip is None):
        raise UserError("--feet plants the feet a --stream's contacts show, in one batch: give a --stream "
                        "and leave out --loop")
    if args.swing != "view" and (args.loop or clip is None):
        raise UserError(f"--swing {args.swing} binds the chains a --stream binds, in one batch: give a --stream "
                        "and leave out --loop")
    if args.loop:
        t0 = time.perf_counter()
        res, tel = replay_loop(character, clip, pairs, args.dt, root_motion=args.root_motion)
        res["loop_seconds"] = time.perf_counter() - t0
    else:
        res, tel = replay_batch(character, clip, pairs, args.dt, flip_y=args.flip_y, root_motion=args.root_motion,
                                symmetry=args.symmetry, symmetry_phase=args.symmetry_phase, feet=args.feet,
                                swing=args.swing)
    names = [str(n) for n in res["joint_names"]]
    digest = poses_digest(res["times"], names, res["world_positions"], res["world_rotations"])
    if args.out:
        save_poses(args.out, res["times"], names, res["world_positions"], res["world_rotations"])
    duration = float(res["times"][-1]) if len(res["times"]) else 0.0
    secs = max(res["loop_seconds"], 1e-9)
    out = {"frames": int(clip.frame_count) if clip is not None else int(sum(t.frame_count for t in character.tracks)), "ticks": int(len(res["times"])), "seconds": round(duration, 6),
           "realtime_factor": round(duration / secs, 1), "poses_sha256": digest,
           "bindings": [{"source": s, "target": t} for s, t in pairs],
           "warnings": (list(clip.warnings) if clip is not None else []) + list(character.meta.get("warnings", [])),
           "notes": list(character.meta.get("_notes", [])),
           "telemetry": tel.summary(), "wall_seconds": round(time.perf_counter() - t_start, 4)}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"replayed {out['frames']} frames as {out['ticks']} ticks ({duration:.2f} s of motion) "
              f"at {out['realtime_factor']:.0f}x real time; poses sha256 {digest[:16]}…")
        if args.out:
            print(f"poses written to {args.out}")
        for w in out["warnings"]:
            print(f"warning: {w}")
        for n in out["notes"]:
            print(f"note: {n}")
    return 0
