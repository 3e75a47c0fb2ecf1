"""``animesh export SOURCE --out FILE.glb|FILE.bvh [--fps N] [--stream FILE --bind ... [--feet]]``

SOURCE is a character file (``Fox.glb`` or ``Fox.glb#Walk`` for one of its animations), a
project or a built-in scene. Without ``--stream`` a character file's own animation is exported
(the first one unless ``#Name`` picks another; the rest pose when it has none). A project exports its own motion (every take and layer, after its edits) for as long as it lasts.
With ``--stream`` the motion comes from retargeting the stream onto SOURCE (``--feet``: its feet
held still during the stream's foot contacts, as ``replay --feet``). BVH files carry rotation channels in ``--channel-order`` (default
ZXY: R = Rz·Rx·Ry, intrinsic) on every joint and position channels on the roots.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from animesh.app import argtypes
from animesh.app.export import export_times, plant_sampled, sample_character
from animesh.app.cmd_replay import add_root_motion_argument
from animesh.app.replay import motion_duration, resolve_pairs, use_root_motion
from animesh.engine.errors import UserError
from animesh.scenes.gltf_export import (
    export_bvh,
    export_glb,
    poses_from_clip,
)
from animesh.scenes.gltf_import import load_gltf
from animesh.scenes.loaders import load_stream, load_target, parse_bind
from animesh.systems.retarget.chains import bind_clip_chains

CHARACTER_SUFFIXES = (".glb", ".gltf")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", type=argtypes.input_spec("target", argtypes.TARGET_NAMES),
                        help="character file (FILE.glb[#Animation]), project or built-in scene")
    parser.add_argument("--out", required=True, type=argtypes.output_file(".glb", ".bvh", new_folder=True),
                        help="output file: .glb or .bvh")
    parser.add_argument("--fps", type=argtypes.finite_float(0.01, 1000), default=30.0,
                        help="key rate of the written animation, 0.01 to 1000 (default 30)")
    parser.add_argument("--stream", default=None, type=argtypes.input_spec("stream", argtypes.STREAM_NAMES),
                        help="motion source to retarget onto SOURCE (file or FILE.glb#Animation)")
    parser.add_argument("--bind", action="append", default=[], metavar="SRC=DST", type=argtypes.bind_pair(),
                        help="source chain = target chain, comma-separated joint names (repeatable)")
    parser.add_argument("--duration", type=argtypes.finite_float(0, argtypes.MAX_SECONDS), default=None,
                        help="seconds to export (default: the stream's, or as long as the project's motion lasts)")
    parser.add_argument("--channel-order", default="ZXY", type=argtypes.channel_order(),
                        help="BVH rotation channel order (default ZXY)")
    add_root_motion_argument(parser)
    parser.add_argument("--feet", action="store_true",
                        help="with --stream: hold the target's feet still while the stream's feet are in contact "
                             "(two-bone IK on LeftUpLeg, LeftLeg, LeftFoot and the right leg, as replay --feet)")


def _bind_stream(character, stream_spec: str, binds: list[str], root_motion: str | None = None):
    """Load the stream and bind it onto the character as ``animesh replay`` does (``--bind
    SRC=TGT`` or the scene's default bindings). RETARGET HOOK. Returns the stream's clip."""

    clip = load_stream(stream_spec)
    pairs = resolve_pairs(character, clip, [parse_bind(b) for b in binds])
    bind_clip_chains(character, clip, pairs)
    use_root_motion(character, clip, pairs, root_motion)
    return clip


def _load_source(spec: str):
    """(character, clip or None) for SOURCE."""
    path, _, anim = spec.partition("#")
    if Path(path).suffix.lower() in CHARACTER_SUFFIXES:
        if not Path(path).is_file():
            raise UserError(f"{path}: file not found")
        asset = load_gltf(path, animation=anim or None)
        clip = next(iter(asset.clips.values())) if asset.clips else None
        return asset.character, clip
    return load_target(spec), None


def run(args) -> int:
    out = Path(args.out)
    kind = out.suffix.lower()
    if kind not in (".glb", ".bvh"):
        raise UserError(f"--out {args.out}: the output must end in .glb or .bvh")
    if not args.fps or args.fps <= 0:
        raise UserError(f"--fps must be positive, got {args.fps}")
    if args.feet and not args.stream:
        raise UserError("--feet plants the feet a --stream's contacts show: give --stream")
    character, clip = _load_source(args.source)
    if args.stream:
        stream = _bind_stream(character, args.stream, args.bind, args.root_motion)
        duration = stream.duration if args.duration is None else args.duration
        poses = sample_character(character, export_times(duration, args.fps))
        if args.feet:
            poses, planted = plant_sampled(character, stream, poses)
            print(f"feet: {', '.join(planted)} held during the stream's contacts" if planted else
                  "feet: no leg named LeftUpLeg, LeftLeg, LeftFoot (or Right…) on both sides: nothing planted")
    elif clip is not None:
        poses = poses_from_clip(character, clip)
    elif character.chains:
        use_root_motion(character, None, [], args.root_motion)
        # A project (or any target carrying bound motion): its own takes and layers, after
        # its edits, for as long as its motion lasts (or --duration).
        duration = motion_duration(character) if args.duration is None else args.duration
        poses = sample_character(character, export_times(duration, args.fps))
    else:
        poses = None
    if kind == ".glb":
        info = export_glb(out, character, poses, fps=args.fps, name=clip.name if clip is not None and not args.stream else "animesh")
        size = f", {info['bytes'] / 1024:.0f} KiB"
    else:
        info = export_bvh(out, character, poses, fps=args.fps, channel_order=args.channel_order)
        size = ""
    print(f"wrote {out}: {info['joints']} joints, {info['keys']} keys at {args.fps:g} fps{size}")
    return 0
