"""``animesh model --stroke S.json --out part.glb|part.animesh``: a rigged part from a stroke.

S.json holds either a list of ``[x, y]`` points or an object with ``points`` and, optionally,
``view``, ``depth``, ``name`` and ``color`` — the fields of the ``sketch`` edit operation, so a
stroke file and a sketch op read the same. ``--view``, ``--depth`` and ``--name`` override the
file's. The part is written as a glTF binary (a skinned mesh in its rest pose) or as an animesh
project, which ``animesh edit`` then grows with more ``sketch`` operations.
"""
from __future__ import annotations

import json
import os

from animesh.app import argtypes
from animesh.engine.errors import FormatError, UserError
from animesh.engine.fileio import read_json
from animesh.scenes.gltf_export import export_glb
from animesh.scenes.project import save_project
from animesh.systems.modeling.part import sketch_part

STROKE_FIELDS = {"points", "view", "depth", "name", "color", "thickness"}


def add_arguments(p) -> None:
    p.add_argument("--stroke", required=True, type=argtypes.input_spec("stroke"),
                   help="JSON: [[x, y], ...] or {\"points\": [...], \"view\"?, \"depth\"?, \"name\"?, \"color\"?, "
                        "\"thickness\"?}")
    p.add_argument("--out", required=True, type=argtypes.output_file(".glb", ".animesh"),
                   help="the part to write: .glb or .animesh")
    p.add_argument("--view", default=None, type=argtypes.view(),
                   help="front (default), back, side, top or X,Y,Z: the view the stroke was drawn in")
    p.add_argument("--depth", type=argtypes.finite_float(-1000, 1000), default=None,
                   help="metres from the world origin along the view direction, -1000 to 1000")
    p.add_argument("--name", default=None, help="joint name prefix (default: the file's, else part)")
    p.add_argument("--thickness", type=argtypes.finite_float(0.2, 2.0), default=None,
                   help="front-to-back depth as a share of round, 0.2 to 2 (default: the file's, else 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def read_stroke(path: str) -> dict:
    """The stroke file as a dict with ``points`` and any of view, depth, name, color."""
    if not os.path.isfile(path):
        raise UserError(f"--stroke {path}: no such file")
    data = read_json(path, "a stroke is a JSON list of [x, y] points or an object with \"points\"")
    if isinstance(data, list):
        data = {"points": data}
    if not isinstance(data, dict) or "points" not in data:
        raise FormatError(f"{path}: a stroke is a JSON list of [x, y] points or an object with \"points\"")
    extra = sorted(set(data) - STROKE_FIELDS - {"op"})
    if extra:
        raise FormatError(f"{path}: unknown field {extra[0]!r} (fields: {', '.join(sorted(STROKE_FIELDS))})")
    return data


def run(args) -> int:
    ext = os.path.splitext(args.out)[1].lower()
    if ext not in (".glb", ".animesh"):
        raise UserError(f"--out {args.out}: write a .glb or an .animesh file")
    folder = os.path.dirname(os.path.abspath(args.out))
    if not os.path.isdir(folder):
        raise UserError(f"--out {args.out}: folder {folder} does not exist")
    s = read_stroke(args.stroke)
    view = args.view if args.view is not None else s.get("view", "front")
    depth = args.depth if args.depth is not None else s.get("depth", 0.0)
    name = args.name if args.name is not None else s.get("name", "part")
    if not isinstance(name, str) or not name:
        raise UserError(f"name must be a non-empty string, got {name!r}")
    try:
        thickness = args.thickness if args.thickness is not None else s.get("thickness", 1.0)
        part = sketch_part(s["points"], view, depth, name, color=s.get("color"), thickness=thickness)
    except UserError as e:
        raise UserError(f"{args.stroke}: {e}") from None
    ch = part.character
    if ext == ".glb":
        export_glb(args.out, ch, None, name=name)
    else:
        save_project(args.out, ch)
    info = part.summary()
    info["out"] = args.out
    if args.json:
        print(json.dumps(info))
    else:
        bones = ch.skeleton.joint_count - len(ch.skeleton.roots())
        print(f"wrote {args.out}: {ch.skeleton.joint_count} joints ({bones} bones), {info['vertices']} vertices, "
              f"{info['triangles']} triangles from a {info['outline_points']}-point outline "
              f"in {1e3 * part.seconds['total']:.0f} ms")
        print("joints: " + ", ".join(ch.skeleton.names))
    return 0
