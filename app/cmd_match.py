"""``animesh match``: which parts of a target a source pose resembles (paper §4)."""
from __future__ import annotations

import json
import time

from animesh.app import argtypes
from animesh.engine.errors import UserError
from animesh.scenes.loaders import load_stream, load_target
from animesh.systems.matching.abstraction import hierarchy_for, simplify_source
from animesh.systems.matching.ranking import (
    character_positions,
    frame_positions,
    match_to_json,
    rank,
    source_view_for,
    suggest_view,
)
from animesh.systems.matching.runner_up import LABELS


def add_arguments(p) -> None:
    p.add_argument("--source", required=True, metavar="FILE[@FRAME]",
                   type=argtypes.input_spec("stream", argtypes.STREAM_NAMES, at_frame=True),
                   help="motion file (.bvh, .mcap recording, 'walk', …) and the frame to match (default 0)")
    p.add_argument("--target", required=True, type=argtypes.input_spec("target", argtypes.TARGET_NAMES),
                   help="scene name (squid), .bvh, .glb/.gltf or .animesh")
    add_view_arguments(p)
    p.add_argument("--no-mirror", dest="mirror", action="store_false", default=None,
                   help="compare the source as the camera sees it; by default it is seen in a mirror "
                        "(its screen x negated), so that the performer's left side matches the "
                        "target's screen left")
    p.add_argument("--top", type=argtypes.integer(1, 10000), default=None, metavar="K",
                   help="how many candidates to list (default: the best 10, and the best of each "
                        "level of detail that has none among them)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def add_view_arguments(p, prefix: str = "") -> None:
    """The arguments that say what is compared and from where: --source-joints, --view and
    --source-view (``match``, and ``replay``/``retarget``/``batch`` with --match)."""
    p.add_argument("--source-joints", default=None, metavar="A,B,...", type=argtypes.joint_names(),
                   help=prefix + "only these source joints take part (comma-separated names)")
    p.add_argument("--view", default="front", metavar="front|side|top|auto|X,Y,Z", type=argtypes.view(),
                   help=prefix + "camera direction for the screen-space comparison (default front)")
    p.add_argument("--source-view", default="device", metavar="device|same|front|side|top|X,Y,Z",
                   help=prefix + "the view the source is seen from: its device's natural view where it has one "
                        "(a Leap hand from above; default), the target's view (same), or another")


def view_options(args, character) -> dict:
    """The keyword arguments of ``match_pairs_for_replay`` that :func:`add_view_arguments` set:
    view (``auto``: the direction that shows most of the target's bones), source_joints (a list
    of names or None) and source_view."""
    view = getattr(args, "view", "front")
    if str(view).strip().lower() == "auto":
        view, _ = suggest_view(character_positions(character), character.skeleton.parent)
    joints = getattr(args, "source_joints", None)
    joints = [j.strip() for j in joints.split(",") if j.strip()] if joints else None
    return {"view": view, "source_joints": joints, "source_view": getattr(args, "source_view", "device")}


def view_settings(args) -> dict:
    """The same options as plain JSON values, for a project's or a batch's settings."""
    return {"view": str(getattr(args, "view", "front")), "source_joints": getattr(args, "source_joints", None),
            "source_view": str(getattr(args, "source_view", "device"))}


def _split_source(spec: str) -> tuple[str, int]:
    path, sep, frame = spec.rpartition("@")
    if sep and frame.strip().lstrip("-").isdigit():
        return path, int(frame)
    if sep and path:
        raise UserError(f"--source {spec!r}: FRAME after '@' must be a whole number")
    return spec, 0


def run(args) -> int:

    if args.top is not None and args.top < 0:
        raise UserError(f"--top {args.top}: must be 0 or more")
    path, frame = _split_source(args.source)
    clip = load_stream(path)
    character = load_target(args.target)
    t0 = time.perf_counter()
    if frame < 0 or frame >= clip.frame_count:
        raise UserError(f"--source {args.source}: frame {frame} is outside 0…{clip.frame_count - 1}")
    src_sk, tgt_sk = clip.skeleton, character.skeleton
    joints = None
    if args.source_joints:
        joints = [j.strip() for j in args.source_joints.split(",") if j.strip()]
        missing = [j for j in joints if j not in src_sk.names]
        if missing:
            raise UserError(f"--source-joints: the source has no joint {', '.join(map(repr, missing))}")
    src_pos = frame_positions(clip, frame)
    tgt_pos = character_positions(character)
    notes: list[str] = []
    view = args.view
    if str(view).strip().lower() == "auto":
        view, fraction = suggest_view(tgt_pos, tgt_sk.parent)
        notes.append(f"view auto: direction {tuple(round(x, 4) for x in view.direction)} shows "
                     f"{fraction:.1%} of the target's bone length")
    hierarchy = hierarchy_for(tgt_pos, tgt_sk.parent)
    source = simplify_source(src_pos, src_sk.parent, src_sk.names, joints)
    source_view, mirror = source_view_for(clip.meta.get("view"), args.source_view, args.mirror,
                                          clip.meta.get("forward"), view)
    if source_view is not None:
        notes.append(f"the source is seen from direction {tuple(round(x, 4) for x in source_view.direction)}, "
                     f"up {tuple(round(x, 4) for x in source_view.up)}" + (" (its device's natural view)"
                                                                           if args.source_view == "device" else ""))
    ranking = rank(hierarchy, source, view, 10 if args.top is None else args.top, src_sk.names,
                   tgt_sk.names, every_level=args.top is None, mirror=mirror, source_view=source_view)
    seconds = time.perf_counter() - t0
    used = ranking.source or source
    out = {
        "candidates": [match_to_json(m, used, src_sk.names, tgt_sk.names) for m in ranking.matches],
        "count": ranking.count,
        "seconds": round(seconds, 6),
        "rank_seconds": round(ranking.seconds, 6),
        "notes": notes + ranking.notes,
        "view": {"direction": [round(float(x), 6) for x in ranking.view.direction],
                 "up": [round(float(x), 6) for x in ranking.view.up]},
        "mirror": ranking.mirror,
        "levels": len(hierarchy.levels),
        "target_root": tgt_sk.names[hierarchy.root] if hierarchy.root >= 0 else None,
    }
    if args.json:
        print(json.dumps(out))
        return 0
    lv = out["levels"]
    print(f"{out['count']} candidate matches over {lv} level{'s' if lv != 1 else ''} of {character.name!r} "
          f"(root {out['target_root']}), {seconds * 1000:.2f} ms")
    for c in out["candidates"]:
        again = f"  ({LABELS[c['runner_up']]})" if c.get("runner_up") else ""
        print(f"#{c['rank']:<3} score {c['score']:+.4f}  level {c['level']}  root {c['root']}{again}")
        for p in c["pairs"]:
            print(f"      {'>'.join(p['source'])}  ->  {'>'.join(p['target'])}")
    for n in out["notes"]:
        print(f"note: {n}")
    return 0
