"""``animesh session --script S.json [--out DIR] [--gif] [--realtime]`` and
``animesh session --recover DIR``: a timed script of commands against one running World (see
app.session). Writes ``DIR/session.animesh`` (the project), ``DIR/session-log.json`` (every
command with its tick and its result or error) and, with ``--gif``, ``DIR/session.gif`` and a
contact sheet ``DIR/session.png``; prints a JSON summary with ``poses_sha256``."""
from __future__ import annotations

import json
import os
import sys
import time

from animesh.app import argtypes
from animesh.app.audience.publish import Audience, FollowCamera, audience_listen
from animesh.app.session.core import Session
from animesh.app.session.runner import AUTOSAVE_NAME, Autosave, GifRecorder, run_commands
from animesh.app.session.script import read_script, under_folder
from animesh.engine.errors import UserError
from animesh.engine.fileio import write_json
from animesh.engine.jit import prepare
from animesh.scenes.project import open_project, save_project


def add_arguments(p) -> None:
    p.add_argument("--script", type=argtypes.input_spec("script"),
                   help="JSON list of {\"t\": seconds, \"do\": command, ...}")
    p.add_argument("--out", default="out", type=argtypes.output_dir(writes=(
        "session.animesh", "session-log.json", "session.gif", "session.png", "autosave.animesh", "autosave-log.json")),
                   help="folder for session.animesh, session-log.json, the GIF and autosaves (default: out)")
    p.add_argument("--gif", action="store_true", help="also write session.gif (what a viewer would see)")
    p.add_argument("--gif-fps", type=argtypes.finite_float(1, 120), default=15.0,
                   help="frames per second of the GIF, 1 to 120 (default 15)")
    p.add_argument("--realtime", action="store_true", help="pace the ticks by the wall clock (live devices)")
    p.add_argument("--recover", metavar="DIR", type=argtypes.input_dir(),
                   help="reopen the autosave in DIR (after a crash) and carry on")
    p.add_argument("--no-autosave", dest="autosave", action="store_false", help="do not autosave into --out")
    p.add_argument("--audience", metavar="[HOST:]PORT", type=audience_listen,
                   help="with --realtime: show the performance to browsers at http://HOST:PORT/ (host 127.0.0.1 unless given)")


def _check_out(folder: str) -> None:
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise UserError(f"--out {folder}: exists and is not a folder")
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as e:
        raise UserError(f"--out {folder}: cannot make the folder: {e.strerror or e}") from None
    if not os.access(folder, os.W_OK):
        raise UserError(f"--out {folder}: not writable")


def run(args) -> int:
    if args.script is None and args.recover is None:
        raise UserError("give --script S.json (a session script) or --recover DIR")
    if not (args.gif_fps > 0 and args.gif_fps <= 120):
        raise UserError(f"--gif-fps {args.gif_fps}: must be in (0, 120]")
    out = args.out if args.recover is None or args.out != "out" else args.recover
    # every save and export of the script writes under --out, never at the paths it names
    commands, moved = under_folder(read_script(args.script), out) if args.script else ([], {})
    _check_out(out)
    # A script may use any of them: load them before its first tick.
    prepare(None, verbose=getattr(args, "verbose", False))
    session = Session()
    recovered = None
    if args.recover is not None:
        path = os.path.join(args.recover, AUTOSAVE_NAME)
        if not os.path.isfile(path):
            raise UserError(f"--recover {args.recover}: no {AUTOSAVE_NAME} there (nothing was autosaved)")
        _, log = open_project(path)
        session.open_log(log)
        ch = session.character
        recovered = {"from": path, "takes": [t.name for t in ch.takes], "edits": log.cursor,
                     "joints": ch.skeleton.joint_count}
    if args.audience is not None and not args.realtime:
        raise UserError("--audience needs --realtime (a performance is watched as it happens)")
    gif = GifRecorder(fps=args.gif_fps) if args.gif else None
    autosave = Autosave(out if args.autosave else None)
    wall = time.perf_counter()
    def say(entry):  # in real time a person is watching: one line per command, as it runs
        state = "ok" if entry["ok"] else entry["error"]
        print(f"animesh session: t {entry['t']:.2f} s {entry['do']}: {state}", file=sys.stderr, flush=True)
    audience = Audience(args.audience) if args.audience is not None else None
    follow = FollowCamera()  # the scene's camera (or a framing), walking with the character
    if audience is not None:
        print(f"animesh session: the audience view is at {audience.url}", file=sys.stderr, flush=True)
    try:
        ticks = run_commands(session, commands, gif=gif, realtime=args.realtime, autosave=autosave,
                             on_command=say if args.realtime else None,
                             on_tick=None if audience is None else
                             lambda s: audience.publish(s, camera=follow(s)))
    finally:
        if audience is not None:
            audience.close()
        session.close()
        autosave.finish()
    wall = time.perf_counter() - wall
    summary = {"ticks": ticks, "seconds": round(ticks * session.dt, 6), "wall_s": round(wall, 3),
               "ticks_per_second": round(ticks / session.tick_seconds, 1) if session.tick_seconds > 0 else None,
               "poses_sha256": session.poses_sha256(),
               "errors": sum(1 for e in session.entries if not e["ok"]), "autosaves": autosave.count}
    if autosave.error:
        summary["autosave_error"] = autosave.error
    if recovered is not None:
        summary["recovered"] = recovered
    if moved:
        summary["written_under_out"] = moved
    if session.character is not None:
        project = os.path.join(out, "session.animesh")
        save_project(project, session.character, session.log)
        summary["project"] = project
        summary["takes"] = [{"name": t.name, "part": t.part, "start": round(t.start, 6), "duration": round(t.duration, 6)}
                            for t in session.character.takes]
    summary["log"] = str(write_json(os.path.join(out, "session-log.json"),
                                    {"script": args.script, "dt": session.dt, "ticks": ticks,
                                     "poses_sha256": summary["poses_sha256"], "entries": session.entries}))
    if gif is not None:
        summary.update(gif.write(out))
    for e in session.entries:
        if not e["ok"]:
            print(f"entry at t={e['t']:g} ({e['do']}): {e['error']}", flush=True)
    print(json.dumps(summary))
    return 0
