"""``animesh inspect``: what a motion, recording, character or project file holds."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from animesh.app import argtypes
from animesh.app.replay import save_poses
from animesh.devices.bvh import read_bvh
from animesh.devices.recording import read_recording, recording_to_clip
from animesh.devices.timeline import stream_summary
from animesh.engine.errors import UserError
from animesh.scenes.gltf_import import inspect_gltf, load_gltf_clip
from animesh.scenes.loaders import (
    BUILTIN_STREAMS,
    SCENES,
    builtin_walk_path,
    check_file,
    load_target,
    split_fragment,
)
from animesh.engine.clock import DEFAULT_DT
from animesh.scenes.project import inspect_project, open_project
from animesh.scenes.static_mesh import STATIC_SUFFIXES
from animesh.systems.fk import forward_kinematics
from animesh.systems.retarget.chains import pose_at
from animesh.systems.retarget.root_motion import shift_positions


def add_arguments(p) -> None:
    p.add_argument("file", type=argtypes.input_spec("any", argtypes.STREAM_NAMES + argtypes.TARGET_NAMES),
                   help="a built-in scene (squid) or stream (walk), .bvh, .mcap, .glb/.gltf[#Animation], "
                        ".animesh or a static mesh (.obj, .ply, .stl, .off)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--poses", metavar="OUT.npz", type=argtypes.output_file(),
                   help="write the file's own forward kinematics, one pose per frame")


def _clip_info(clip) -> dict:
    m = clip.meta
    return {"kind": "motion", "joints": clip.skeleton.names, "parents": clip.skeleton.parent.tolist(),
            "frames": clip.frame_count, "frame_time": m.get("frame_time", float(np.median(np.diff(clip.times))) if clip.frame_count > 1 else None),
            "duration": clip.duration, "channel_orders": m.get("rotation_orders", {}),
            "end_sites": m.get("end_sites", []), "declared_frames": m.get("declared_frames"),
            "warnings": list(clip.warnings)}


def _write_poses(path, clip) -> None:
    if clip.world_positions is not None:
        wp = clip.world_positions
        wr = np.broadcast_to(np.array([0.0, 0, 0, 1]), wp.shape[:2] + (4,)).copy()
    else:
        wp, wr = forward_kinematics(clip.skeleton, None, clip.local_rotations, clip.local_translations)
    save_poses(path, clip.times - clip.times[0], clip.skeleton.names, wp, wr, option="--poses")


def _brief(value):
    """An edit-log entry with its arrays as their shapes (a take's tracks hold thousands of
    numbers): what the op did, readable."""
    if isinstance(value, np.ndarray):
        return f"array{tuple(value.shape)}"
    if isinstance(value, dict):
        return {k: _brief(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_brief(v) for v in value]
    return value


def character_info(character) -> dict:
    """What ``inspect`` reports for a built-in scene (or any Character)."""
    sk, skin = character.skeleton, character.skin
    return {"kind": "scene", "name": character.name, "skeleton_joints": list(sk.names),
            "skeleton_parents": [int(p) for p in sk.parent],
            "vertices": int(skin.vertex_count) if skin is not None else 0,
            "triangles": int(len(skin.triangles)) if skin is not None else 0,
            "default_binds": [{"source": list(s), "target": list(t)} for s, t in character.default_binds],
            "shapes": [s[0] for s in character.shapes()], "warnings": list(character.meta.get("warnings", []))}


def op_line(op: dict) -> str:
    """One edit-log op as one line: its name and its fields, arrays and long lists as their
    size ("merge: part=tentacle1_6 onto=mantle time=0.5")."""
    def short(v):
        if isinstance(v, np.ndarray):
            return f"array{tuple(v.shape)}"
        if isinstance(v, (list, tuple)):
            return f"[{len(v)} item{'' if len(v) == 1 else 's'}]" if len(v) > 4 or any(isinstance(x, (list, dict)) for x in v) \
                else "[" + ", ".join(map(str, v)) + "]"
        if isinstance(v, dict):
            return f"{{{len(v)} fields}}"
        if isinstance(v, float):
            return f"{v:.6g}"
        return str(v)
    fields = " ".join(f"{k}={short(v)}" for k, v in op.items() if k != "op")
    return f"{op.get('op', '?')}: {fields}" if fields else str(op.get("op", "?"))


def _project_info(path) -> tuple[dict, object]:
    """``inspect_project``'s summary with the takes as a short list (each where it plays now)
    and the edit log one line per op (``edit_log_lines``; ``--json`` keeps the ops too)."""
    info = inspect_project(path)
    character, _ = open_project(path)
    ops = info.pop("edit_log", [])
    info["takes"] = [{"name": t.name, "part": t.part, "start": round(character.take_start(t), 6),
                      "duration": round(float(t.duration), 6), "layer": int(t.layer), "muted": bool(t.muted)}
                     for t in character.takes]
    info["edit_log_lines"] = [op_line(op) for op in ops]
    info["edit_log"] = [_brief(op) for op in ops]
    return info, character


def _write_project_poses(path, out: str, character) -> None:
    """The project's own motion (every unmuted take and bound track, each where it plays now)
    posed at the session's tick rate from 0 to where the last of it ends."""
    end = max(character.timeline_end(), character.motion_end())
    if end <= 0 or not character.chains:
        raise UserError(f"{path}: has no takes or bound motion to write poses of")
    times = np.arange(int(np.floor(end / DEFAULT_DT + 1e-9)) + 1, dtype=np.float64) * DEFAULT_DT
    wp, wr = pose_at(character, times)
    wp = shift_positions(character, times, wp)  # the root travel of its takes (and its retarget)
    save_poses(out, times, character.skeleton.names, wp, wr, option="--poses")


def run(args) -> int:
    if args.file in SCENES:  # the names every command that reads a character takes
        info, clip = character_info(load_target(args.file)), None
        if args.poses:
            raise UserError(f"{args.file}: a built-in scene has no motion of its own to write poses of")
        return _print(info, args.json)
    spec = str(builtin_walk_path()) if args.file in BUILTIN_STREAMS else args.file
    path, frag = split_fragment(spec)
    if not Path(path).exists() and not Path(path).suffix:
        raise UserError(f"{path}: no such file or built-in name (scenes: {', '.join(SCENES)}; "
                        f"streams: {', '.join(BUILTIN_STREAMS)})")
    check_file(path)
    ext = Path(path).suffix.lower()
    clip = None
    if ext == ".bvh":
        clip = read_bvh(path)
        info = _clip_info(clip)
    elif ext == ".mcap":
        rec = read_recording(path)
        info = {"kind": "recording", "routes": {}, "warnings": list(rec.warnings),
                "faults": [e for e in rec.events if isinstance(e, dict)][:100] if hasattr(rec, "events") else []}
        units = {e["stream"]: e for e in rec.events if isinstance(e, dict) and e.get("event") == "units"}
        for name, (topo, frames) in rec.streams.items():
            info["routes"][name] = {"joints": topo.skeleton.names, "kind": topo.kind, **stream_summary(frames)}
            if name in units:  # what a Kinect bridge's numbers were (the frames hold metres)
                info["routes"][name]["units"] = {k: units[name].get(k) for k in ("units", "how", "problem")}
        if rec.streams:
            clip = recording_to_clip(rec, frag)
            info["frames"] = clip.frame_count
            info["joints"] = clip.skeleton.names
    elif ext in (".glb", ".gltf"):
        info = inspect_gltf(path)
        if args.poses:
            clip = load_gltf_clip(spec)
    elif ext == ".animesh":
        info, project = _project_info(path)
        if args.poses:
            _write_project_poses(path, args.poses, project)
            info["poses"] = args.poses
            return _print(info, args.json)
    elif ext in STATIC_SUFFIXES:
        info = dict(character_info(load_target(spec)), kind="shape")
    else:
        raise UserError(f"{path}: cannot inspect {ext or 'a file without suffix'} (expected .bvh, .mcap, .glb, .gltf, .animesh)")
    if args.poses:
        if clip is None:
            raise UserError(f"{path}: has no motion to write poses of")
        _write_poses(args.poses, clip)
        info["poses"] = args.poses
    return _print(info, args.json)


def _print(info: dict, as_json: bool) -> int:
    if as_json:
        print(json.dumps(info, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))
    else:
        for k, v in info.items():
            if k == "edit_log" and "edit_log_lines" in info:
                continue
            if k == "edit_log_lines":
                print(f"edit_log: {len(v)} ops")
                for i, line in enumerate(v):
                    print(f"  {i + 1:3d}. {line}")
                continue
            if k == "takes" and v and isinstance(v[0], dict):
                print(f"takes: {len(v)}")
                for t in v:
                    print(f"  {t['name']:<14} part {t['part']:<16} start {t['start']:8.3f} s  "
                          f"duration {t['duration']:7.3f} s  layer {t['layer']}{'  muted' if t['muted'] else ''}")
                continue
            if isinstance(v, list) and len(v) > 12:
                v = f"{len(v)} items: {', '.join(map(str, v[:8]))}, …"
            print(f"{k}: {v}")
    return 0
