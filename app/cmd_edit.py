"""``animesh retarget``, ``animesh edit`` and ``animesh pose``: make a project, edit it without
losing its motion (paper §6), and read its world poses."""
from __future__ import annotations

import json
import os

import numpy as np

from animesh.app import argtypes
from animesh.app.cmd_match import add_view_arguments, view_options, view_settings
from animesh.app.cmd_replay import add_root_motion_argument, add_symmetry_arguments
from animesh.app.replay import follow_symmetric, resolve_pairs
from animesh.components.character import Character
from animesh.engine.errors import UserError
from animesh.engine.fileio import read_json
from animesh.scenes.loaders import load_stream, load_target, parse_bind
from animesh.scenes.project import open_project, save_project
from animesh.systems.editing.log import EditLog
from animesh.systems.editing.take_ops import AddTake
from animesh.systems.matching.ranking import match_pairs_for_replay
from animesh.systems.retarget.chains import bind_clip_chains, pose_at
from animesh.systems.retarget.root_motion import KEY as ROOT_MOTION
from animesh.systems.retarget.root_motion import attach_root_motion, shift_positions


def _check_out(path: str) -> None:
    if not path.endswith(".animesh"):
        raise UserError(f"--out {path}: a project file ends with .animesh")
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise UserError(f"--out {path}: folder {d} does not exist")


def _open(path: str):
    """(character, EditLog) of a project, or of any other target (a scene name, a .glb, a .bvh)
    with an empty log: every command that reads a character takes the same names."""
    if not path.endswith(".animesh"):
        character = load_target(path)
        return character, EditLog(character)
    if not os.path.isfile(path):
        raise UserError(f"{path}: no such project file")
    return open_project(path)


def add_arguments_retarget(p) -> None:
    p.add_argument("--stream", required=True, type=argtypes.input_spec("stream", argtypes.STREAM_NAMES),
                   help="motion file: .bvh, .mcap recording, FILE.glb#Anim, or 'walk'")
    p.add_argument("--target", required=True, type=argtypes.input_spec("target", argtypes.TARGET_NAMES),
                   help="scene name (squid), .bvh, .glb/.gltf or .animesh (a project: its edit log is kept and "
                        "the motion added as a new layer)")
    p.add_argument("--bind", action="append", default=[], metavar="SRC=TGT", type=argtypes.bind_pair(),
                   help="source chain = target chain, comma-separated joint names root→tip (repeatable; "
                        "default: the target's suggested bindings, or joint by joint when the stream's joints "
                        "have the target's names)")
    p.add_argument("--match", type=argtypes.integer(0, 9999), default=None, metavar="K",
                   help="bind the K-th match candidate of the stream's first frame instead of --bind (as replay)")
    p.add_argument("--extend", action="store_true", help="with --match: extend chains along the sub-tree to a leaf")
    p.add_argument("--no-mirror", dest="mirror", action="store_false", default=None,
                   help="with --match: compare the source as the camera sees it, not as in a mirror")
    add_view_arguments(p, "with --match: ")
    add_root_motion_argument(p)
    add_symmetry_arguments(p)
    p.add_argument("--flip-y", action="store_true",
                   help="flip the y axis of the target chain bases (as replay --flip-y); stored in the project")
    p.add_argument("--out", required=True, type=argtypes.output_file(".animesh"),
                   help="the project to write (.animesh)")


def retarget_pairs(args, character, clip):
    """The binding pairs of ``retarget``/``replay``: --match K, --bind, or the defaults."""
    if args.match is not None:
        if args.bind:
            raise UserError("give either --bind or --match, not both")
        return match_pairs_for_replay(clip, character, args.match, "extend" if args.extend else "stop",
                                      mirror=args.mirror, **view_options(args, character))
    return resolve_pairs(character, clip, [parse_bind(b) for b in args.bind])


def run_retarget(args) -> int:
    _check_out(args.out)
    clip = load_stream(args.stream)
    character, log = _open(args.target)
    onto_project = args.target.endswith(".animesh")
    # Bind on a bare copy of the character (its skeleton and modeling pose): the new motion's
    # tracks and chains, with the bases and frames the binding fixes now.
    bare = Character(character.name, character.skeleton, modeling=character.modeling.copy())
    bare.meta, bare.default_binds = character.meta, list(character.default_binds)
    pairs = retarget_pairs(args, bare, clip)
    if not pairs:
        raise UserError(f"nothing to bind: give --bind SRC=TGT or --match K for target {args.target}")
    if args.symmetry_phase and not args.symmetry:
        raise UserError("--symmetry-phase needs --symmetry")
    try:
        bound = bind_clip_chains(bare, clip, pairs, flip_y=args.flip_y)
        if args.symmetry:
            follow_symmetric(bare, bound, args.symmetry, args.symmetry_phase)
    except ValueError as e:
        raise UserError(f"binding failed: {e}") from None
    bare.meta = dict(bare.meta)
    note = attach_root_motion(bare, clip, pairs, args.root_motion)
    if note:
        bare.meta.setdefault("_notes", []).append(note)
    settings = {"stream": args.stream, "match": args.match, "extend": bool(args.extend), "flip_y": bool(args.flip_y),
                "symmetry": args.symmetry, "symmetry_phase": float(args.symmetry_phase),
                "bindings": [[list(s), list(t)] for s, t in pairs]}
    if args.match is not None:
        settings.update(view_settings(args))
    if onto_project or log.ops:
        op = AddTake(name_=f"retarget {os.path.basename(args.stream)}", part=bare.chains[0].target_joints[0],
                     start=0.0, duration=clip.duration, layer=None, tracks=list(bare.tracks), chains=list(bare.chains))
        try:
            current = log.apply(op)
        except UserError as e:
            raise UserError(f"{args.target}: {e}") from None
    else:
        # A fresh target (a scene, a glTF, a BVH) carries no motion yet: it gets the new one.
        current = character
        current.tracks, current.chains, current.bindings = bare.tracks, bare.chains, bare.bindings
        log = None
    current.meta = dict(current.meta, retarget=settings)
    settings["root_motion"] = bare.meta[ROOT_MOTION]["mode"] if ROOT_MOTION in bare.meta else "off"
    if ROOT_MOTION in bare.meta:
        current.meta[ROOT_MOTION] = bare.meta[ROOT_MOTION]
    else:
        current.meta.pop(ROOT_MOTION, None)
    save_project(args.out, current, log)
    layer = f" as layer {max(c.layer for c in current.chains)}" if onto_project else ""
    print(f"wrote {args.out}: {current.skeleton.joint_count} joints, {len(bare.chains)} bound chains{layer}, "
          f"{clip.duration:.2f} s of motion")
    for n in bare.meta.get("_notes", []):
        print(f"note: {n}")
    return 0


def add_arguments_edit(p) -> None:
    p.add_argument("project", type=argtypes.input_spec("project", argtypes.TARGET_NAMES, rewritten=True),
                   help="the project to edit (.animesh)")
    p.add_argument("--ops", required=True, type=argtypes.input_spec("ops"),
                   help="JSON file: a list of operations, each {\"op\": name, ...}")
    p.add_argument("--out", required=True, type=argtypes.output_file(".animesh"),
                   help="the edited project to write (.animesh; may be the project itself: it is replaced whole, "
                        "its edit log keeps what undo needs)")


def run_edit(args) -> int:
    _check_out(args.out)
    if not os.path.isfile(args.ops):
        raise UserError(f"--ops {args.ops}: no such file")
    ops = read_json(args.ops)
    character, log = _open(args.project)
    try:
        current = log.run(ops)
    except UserError as e:
        raise UserError(f"{args.ops}: {e}; {args.project} left unchanged") from None
    save_project(args.out, current, log)
    print(f"wrote {args.out}: {len(log.ops)} operations in the log (at {log.cursor}), "
          f"{current.skeleton.joint_count} joints in {len(current.shapes())} shapes")
    return 0


def add_arguments_pose(p) -> None:
    p.add_argument("project", type=argtypes.input_spec("project", argtypes.TARGET_NAMES), help="the project (.animesh)")
    p.add_argument("--times", required=True, type=argtypes.times_list(),
                   help=f"comma-separated times in seconds from 0 to {argtypes.MAX_SECONDS:g}, "
                        f"at most {argtypes.MAX_TIMES}, e.g. 0,0.5,1")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _times(text: str) -> np.ndarray:
    try:
        t = np.array([float(x) for x in text.split(",") if x.strip()], np.float64)
    except ValueError:
        raise UserError(f"--times {text!r}: expected comma-separated numbers") from None
    if len(t) == 0 or not np.all(np.isfinite(t)):
        raise UserError(f"--times {text!r}: expected at least one finite time")
    return t


def pose_report(character, times) -> dict:
    pos, rot = pose_at(character, np.asarray(times, np.float64))
    pos = shift_positions(character, np.asarray(times, np.float64), pos)  # the project's root motion
    return {"joints": list(character.skeleton.names), "times": [float(x) for x in times],
            "positions": np.round(pos, 12).tolist(), "rotations": np.round(rot, 12).tolist(),
            "shapes": character.shapes()}


def run_pose(args) -> int:
    t = _times(args.times)
    character, _ = _open(args.project)
    out = pose_report(character, t)
    if args.json:
        print(json.dumps(out))
        return 0
    for i, ti in enumerate(out["times"]):
        print(f"t = {ti:g} s")
        for j, name in enumerate(out["joints"]):
            p, q = out["positions"][i][j], out["rotations"][i][j]
            print(f"  {name:24s} pos ({p[0]: .4f}, {p[1]: .4f}, {p[2]: .4f})  rot ({q[0]: .4f}, {q[1]: .4f}, {q[2]: .4f}, {q[3]: .4f})")
    print(f"{len(out['shapes'])} shape(s): " + "; ".join(s[0] for s in out["shapes"]))
    return 0
