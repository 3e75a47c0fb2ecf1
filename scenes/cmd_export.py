"""``animesh export SOURCE --out FILE.glb|FILE.bvh [--fps N] [--stream FILE --bind ...]``

SOURCE is a character file (``Fox.glb`` or ``Fox.glb#Walk`` for one of its animations), a
project or a built-in scene. Without ``--stream`` a character file's own animation is exported
(the first one unless ``#Name`` picks another; the rest pose when it has none). With
``--stream`` the motion comes from retargeting the stream onto SOURCE (see
:func:`_sample_character`). BVH files carry rotation channels in ``--channel-order`` (default
ZXY: R = Rz·Rx·Ry, intrinsic) on every joint and position channels on the roots.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from components import quat
from engine.errors import UserError

from .gltf_export import SampledPoses, export_bvh, export_glb, poses_from_clip

CHARACTER_SUFFIXES = (".glb", ".gltf")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", help="character file (FILE.glb[#Animation]), project or built-in scene")
    parser.add_argument("--out", required=True, help="output file: .glb or .bvh")
    parser.add_argument("--fps", type=float, default=30.0, help="key rate of the written animation (default 30)")
    parser.add_argument("--stream", default=None, help="motion source to retarget onto SOURCE (file or FILE.glb#Animation)")
    parser.add_argument("--bind", action="append", default=[], metavar="SRC=DST",
                        help="source chain = target chain, comma-separated joint names (repeatable)")
    parser.add_argument("--duration", type=float, default=None, help="seconds to export with --stream (default: the stream's)")
    parser.add_argument("--channel-order", default="ZXY", help="BVH rotation channel order (default ZXY)")


def _sample_character(character, times: np.ndarray) -> SampledPoses:
    """Poses of a character driven by its motion library at ``times`` (T,) seconds.

    RETARGET HOOK: uses ``systems.retarget.animation_at(character, t)`` (the composed animation
    rotations, DESIGN contract) and the skeleton's offsets as translations; the owner of the
    retarget system may replace the body (e.g. to add root motion from ``pose_at``)."""
    try:
        from systems.retarget import animation_at
    except ImportError:
        raise UserError("export with --stream needs the retarget system (systems.retarget), not available in this build") from None
    sk = character.skeleton
    base = quat.multiply(sk.rest_rotation, character.modeling)
    rot = np.stack([quat.multiply(base, animation_at(character, float(t))) for t in times])
    trans = np.broadcast_to(sk.offset, (len(times),) + sk.offset.shape).copy()
    return SampledPoses(times, rot, trans)


def _bind_stream(character, stream_spec: str, binds: list[str]):
    """Load the stream and bind it onto the character. RETARGET HOOK (scenes.loaders and
    systems.retarget own this); returns the stream's duration in seconds."""
    try:
        from scenes.loaders import load_stream
        from systems.retarget import bind_chain, track_from_clip
    except ImportError:
        raise UserError("export with --stream needs scenes.loaders and systems.retarget, not available in this build") from None
    clip = load_stream(stream_spec)
    pairs = [tuple(part.split(",") for part in b.split("=", 1)) for b in binds]
    if any(len(p) != 2 for p in pairs):
        raise UserError("--bind takes SRC=DST, each a comma-separated chain of joint names")
    pairs = pairs or list(character.default_binds)
    if not pairs:
        raise UserError("--stream needs at least one --bind SRC=DST (the target has no default bindings)")
    for src, dst in pairs:
        character.tracks.append(track_from_clip(clip, list(src), view=(0, 0, -1), up=(0, 1, 0)))
        bind_chain(character, list(dst), len(character.tracks) - 1)
    return clip.duration


def _load_source(spec: str):
    """(character, clip or None) for SOURCE."""
    path, _, anim = spec.partition("#")
    if Path(path).suffix.lower() in CHARACTER_SUFFIXES:
        from .gltf_import import load_gltf
        if not Path(path).is_file():
            raise UserError(f"{path}: file not found")
        asset = load_gltf(path, animation=anim or None)
        clip = next(iter(asset.clips.values())) if asset.clips else None
        return asset.character, clip
    try:
        from scenes.loaders import load_target
    except ImportError:
        raise UserError(f"cannot load {spec!r}: only .glb/.gltf character files are supported in this build") from None
    return load_target(spec), None


def run(args) -> int:
    out = Path(args.out)
    kind = out.suffix.lower()
    if kind not in (".glb", ".bvh"):
        raise UserError(f"--out {args.out}: the output must end in .glb or .bvh")
    if not args.fps or args.fps <= 0:
        raise UserError(f"--fps must be positive, got {args.fps}")
    character, clip = _load_source(args.source)
    if args.stream:
        duration = _bind_stream(character, args.stream, args.bind)
        if args.duration is not None:
            duration = args.duration
        n = int(np.floor(duration * args.fps + 1e-6)) + 1
        poses = _sample_character(character, np.arange(n) / args.fps)
    elif clip is not None:
        poses = poses_from_clip(character, clip)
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
