"""``animesh studio [TARGET | PROJECT.animesh] [--stream S | --device ROUTE]``: the paper's whole
workflow in one window (app.studio). Every action is a session command; the session log
(``OUT/session-log.json``) replays headless to the same project, and the studio autosaves into
``OUT`` (``--recover OUT`` reopens it after a crash)."""
from __future__ import annotations

import os

from animesh.app import argtypes
from animesh.app.audience.publish import Audience, audience_listen
from animesh.app.demo_output import parse_size
from animesh.app.session.runner import AUTOSAVE_NAME
from animesh.app.studio.controller import Studio
from animesh.app.studio.window import StudioWindow
from animesh.engine.errors import UserError
from animesh.engine.jit import prepare
from animesh.systems.render.renderer import display_available


def add_arguments(p) -> None:
    p.add_argument("target", nargs="?", type=argtypes.input_spec("target", argtypes.TARGET_NAMES), help="squid, a .glb/.gltf/.bvh character or an .animesh project")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--stream", type=argtypes.input_spec("stream", argtypes.STREAM_NAMES), help="a recorded stream as the performer: walk, FILE.bvh, FILE.mcap#stream, "
                                      "FILE.glb#Anim")
    src.add_argument("--device", type=argtypes.route(), help="a live device route (see animesh devices): osceleton, leap, serial:PATH, ...")
    p.add_argument("--out", default=os.path.join("out", "studio"), type=argtypes.output_dir(writes=(
        "session-log.json", "session-script.json", "autosave.animesh", "autosave-log.json")),
                   help="folder for session-log.json, the autosave and the error log (default: out/studio)")
    p.add_argument("--size", default="1280x720", type=argtypes.image_size(), help="window size WIDTHxHEIGHT (default 1280x720)")
    p.add_argument("--msaa", default="auto",
                   help="viewport antialiasing samples: auto (none on software GL), 0, 2, 4, 8")
    p.add_argument("--fps", type=argtypes.finite_float(0, 1000), default=60.0,
                   help="frame rate cap (0: none; the simulation ticks at 120 Hz anyway)")
    p.add_argument("--root-motion", choices=("off", "scale", "copy"), default=None,
                   help="the performer's travel moves the character: scale (the default, by the ratio of hip heights), "
                        "copy or off; a project opened keeps its own; the Matching panel changes it")
    p.add_argument("--count-in", type=argtypes.finite_float(0, 10), default=3.0, help="seconds counted in before a take records (default 3)")
    p.add_argument("--camera-device",
                   help="a six-axis controller that orbits and zooms the camera (spacemouse, hid:MAP.json)")
    p.add_argument("--recover", metavar="DIR", type=argtypes.input_dir(), help="reopen DIR's autosave (after a crash) and carry on")
    p.add_argument("--no-autosave", dest="autosave", action="store_false", help="do not autosave into --out")
    p.add_argument("--status", metavar="FILE", type=argtypes.output_file(".json", new_folder=True), help="keep a JSON status file up to date (tests, benchmarks)")
    p.add_argument("--bench", type=argtypes.finite_float(0.1, 3600, wall_clock=True), metavar="SECONDS", help="close by itself after SECONDS, writing frame times")
    p.add_argument("--audience", metavar="[HOST:]PORT", type=audience_listen,
                   help="show the performance to browsers at http://HOST:PORT/ (host 127.0.0.1 unless given)")
    p.add_argument("--no-lod", dest="lod", action="store_false",
                   help="always draw the full mesh (by default a decimated one when the character is small on screen)")
    p.add_argument("--bench-out", metavar="FILE", type=argtypes.output_file(".json", new_folder=True), help="where --bench writes its figures (JSON)")


def _msaa(text: str) -> int | None:
    if text == "auto":
        return None
    try:
        n = int(text)
    except ValueError:
        n = -1
    if n not in (0, 1, 2, 4, 8, 16):
        raise UserError(f"--msaa {text!r}: use auto, 0, 2, 4, 8 or 16")
    return n


def run(args) -> int:
    size = parse_size(args.size)
    msaa = _msaa(args.msaa)
    if not (args.count_in >= 0 and args.count_in <= 10):
        raise UserError(f"--count-in {args.count_in}: use 0 to 10 seconds")
    if args.fps < 0:
        raise UserError(f"--fps {args.fps}: must be ≥ 0")
    ok, why = display_available()
    if not ok:
        raise UserError(f"the studio needs a display: {why} (headless sessions: animesh session --script)")
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise UserError(f"--out {args.out}: exists and is not a folder")
    prepare(None, verbose=getattr(args, "verbose", False))  # every kernel a session may use, with progress
    studio = Studio(args.out, autosave=args.autosave)
    studio.count_in_seconds = float(args.count_in)
    if args.root_motion is not None:
        studio.root_motion = args.root_motion
    first = None
    if args.recover is not None:
        path = os.path.join(args.recover, AUTOSAVE_NAME)
        if not os.path.isfile(path):
            raise UserError(f"--recover {args.recover}: no {AUTOSAVE_NAME} there (nothing was autosaved)")
        first = studio.open(path)
    elif args.target:
        first = studio.open(args.target)
    if first is not None and not first["ok"]:
        raise UserError(studio.message)
    if args.stream:
        entry = studio.connect_stream(args.stream, loop=True)
        if not entry["ok"]:
            raise UserError(studio.message)
    elif args.device:
        studio.connect_device(args.device)  # a device not there yet: the window says so and can reconnect
    win = StudioWindow(studio, size=size, msaa=msaa, fps=args.fps, status=args.status,
                       camera_device=args.camera_device, bench=args.bench, bench_out=args.bench_out,
                       lod=args.lod)
    studio.reset_view()
    if args.audience is not None:
        win.audience = Audience(args.audience)
        print(f"animesh studio: the audience view is at {win.audience.url}", flush=True)
    try:
        return win.run()
    finally:
        if win.audience is not None:
            win.audience.close()
