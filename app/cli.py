"""The ``animesh`` command line. Each command lives in ``app/cmd_<name>.py`` with
``add_arguments(parser)`` and ``run(args) -> int``; bad input ends with one line on stderr and
exit status 2, never a traceback.

A command whose code sits above app (``bench``, in benchmarks/, which imports app) is declared in
pyproject.toml as an entry point of the group ``animesh.commands``: a module with ``HELP``,
``add_arguments`` and ``run``. app finds it there and never imports it by name.

Only the command being run is imported (start-up time: the others pull in numba kernels, GL and
Dask); that one lazy import, of the app's own modules named in ``COMMANDS``, is the only
``importlib`` use in the package, and the architecture test holds it to that."""
from __future__ import annotations

import argparse
import errno
import importlib
import os
import signal
import sys
import threading
import warnings
from importlib.metadata import entry_points

from animesh.app.argtypes import check_outputs_not_inputs
from animesh.engine.errors import UserError
from animesh.scenes.gltf_file import allow_buffers_outside

_WRITE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.ENAMETOOLONG, errno.EPIPE)
MESSAGE_LIMIT = 240  # characters of one refusal line: it names the bad value, never echoes all of it

# command → (module, add_arguments name, run name, help)
COMMANDS = {
    "demo": ("animesh.app.cmd_demo", "add_arguments", "run", "the squid driven by the built-in walk (window or GIF)"),
    "replay": ("animesh.app.cmd_replay", "add_arguments", "run", "replay a stream onto a target, headless and deterministic"),
    "inspect": ("animesh.app.cmd_inspect", "add_arguments", "run", "what a motion, recording, character or project file holds"),
    "info": ("animesh.app.cmd_info", "add_arguments", "run", "versions, threading layer, OpenGL renderer"),
    "match": ("animesh.app.cmd_match", "add_arguments", "run", "rank the parts of a target that a source pose resembles"),
    "retarget": ("animesh.app.cmd_edit", "add_arguments_retarget", "run_retarget", "make a project: a target with a stream's motion bound"),
    "edit": ("animesh.app.cmd_edit", "add_arguments_edit", "run_edit", "apply motion-preserving edits to a project"),
    "pose": ("animesh.app.cmd_edit", "add_arguments_pose", "run_pose", "world poses of a project's joints at given times"),
    "export": ("animesh.app.cmd_export", "add_arguments", "run", "export an animated character as .glb or .bvh"),
    "devices": ("animesh.app.cmd_devices", "add_arguments", "run", "the device routes and what was found"),
    "record": ("animesh.app.cmd_record", "add_arguments", "run", "record a live device to a file"),
    "session": ("animesh.app.cmd_session", "add_arguments", "run", "run a timed script of commands against one running World"),
    "batch": ("animesh.app.cmd_batch", "add_arguments", "run", "retarget a motion library onto targets on Dask; check against a golden file"),
    "model": ("animesh.app.cmd_model", "add_arguments", "run", "a rigged part (mesh, skeleton, skin) from a sketched stroke"),
    "studio": ("animesh.app.cmd_studio", "add_arguments", "run", "the whole workflow in one window: perform, match, record, edit, save"),
    "kiosk": ("animesh.app.cmd_kiosk", "add_arguments", "run", "an unattended installation: children animate creatures with their bodies"),
}


PLUGIN_GROUP = "animesh.commands"


def plugin_commands() -> dict:
    """The commands declared in pyproject.toml's ``animesh.commands`` entry points (``bench``):
    name → entry point, whose module has ``HELP``, ``add_arguments(parser)`` and ``run(args)``."""
    return {ep.name: ep for ep in entry_points(group=PLUGIN_GROUP) if ep.name not in COMMANDS}


def one_line(text: str, limit: int = MESSAGE_LIMIT) -> str:
    """The first line of ``text`` within ``limit`` characters: the longest word (a value the user
    gave) is shortened first, so the line still says what was wrong with what."""
    line = (str(text).splitlines() or [""])[0]
    while len(line) > limit:
        words = line.split(" ")
        i = max(range(len(words)), key=lambda k: len(words[k]))
        if len(words[i]) <= 40:
            return line[:limit - 1] + "…"
        over = len(line) - limit
        keep = max(24, len(words[i]) - over - 24)
        words[i] = f"{words[i][:keep]}…({len(words[i])} characters)"
        line = " ".join(words)
    return line


class _Parser(argparse.ArgumentParser):
    def __init__(self, *a, **kw):
        # "--tar" for "--target" would make a misspelt option mean another one.
        kw.setdefault("allow_abbrev", False)
        super().__init__(*a, **kw)

    def error(self, message):  # one line, exit 2
        sub = self.prog.split()[-1] if " " in self.prog else ""
        self.exit(2, one_line(f"animesh{' ' + sub if sub else ''}: {message}") + "\n")

    def _get_values(self, action, arg_strings):
        # argparse drops "--" from an option's values, so ``--out=--`` would give a list (no
        # value, no type check): refuse it as a missing value instead.
        if action.option_strings and action.nargs is None and arg_strings == ["--"]:
            self.error(f"argument {'/'.join(action.option_strings)}: expected one argument")
        return super()._get_values(action, arg_strings)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``only``, just that command's module is imported (fast start-up)."""
    p = _Parser(prog="animesh", description="Real-time puppetry engine after the AniMesh paper.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    plugins = plugin_commands()
    for name in [*COMMANDS, *plugins]:
        wanted = only is None or name == only
        # A command module that fails to import is our bug: it shows, it is not hidden.
        if name in COMMANDS:
            mod, add, run, helptext = COMMANDS[name]
            m = importlib.import_module(mod) if wanted else None
        else:
            m = plugins[name].load() if wanted else None
            add, run, helptext = "add_arguments", "run", getattr(m, "HELP", None)
        sp = sub.add_parser(name, help=helptext, description=helptext)
        sp.add_argument("--verbose", action="store_true",
                        help="report start-up work (kernels being compiled or loaded) on stderr, "
                             "even when it is not a terminal")
        sp.add_argument("--allow-outside", action="store_true",
                        help="let a glTF's buffers name files outside the glTF's own folder")
        if m is None:
            continue
        getattr(m, add)(sp)
        sp.set_defaults(_run=getattr(m, run), _parser=sp)
    return p


def command_names() -> list[str]:
    """Every command ``animesh`` has: the app's own, then the declared ones."""
    return [*COMMANDS, *plugin_commands()]


def _terminated(signum, frame):
    # SIGTERM unwinds like Ctrl-C does, so `finally` blocks run: a save in progress removes its
    # temporary file and leaves the target as it was.
    raise SystemExit(128 + signum)


def _say(text: str) -> None:
    try:
        print(one_line(text), file=sys.stderr)
    except OSError:
        pass


def _flush_stdout(command: str) -> int | None:
    """Flush stdout inside the command, so a full disk or /dev/full behind it is one line and
    status 2 rather than Python's "Exception ignored" at exit."""
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        pass
    except OSError as e:
        _say(f"animesh {command}: cannot write the output: {e.strerror or e}")
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 (the interpreter's final flush goes nowhere)
        return 2
    return None


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        os.getcwd()
    except FileNotFoundError:
        _say("animesh: the working folder no longer exists: change to an existing folder and run it again")
        return 2
    names = command_names()
    parser = build_parser(argv[0] if argv and argv[0] in names else None)
    try:
        args = parser.parse_args(argv)  # a bad argument: one line on stderr (``_Parser.error``), status 2
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 2
    if not args.command:
        _say(f"animesh: give a command: {', '.join(names)} (animesh --help says what each does)")
        return 2
    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminated)
    allow_buffers_outside(args.allow_outside)
    with warnings.catch_warnings():
        if not args.verbose:
            # numpy's RuntimeWarning and the like are for developers; a user sees results or one line.
            warnings.simplefilter("ignore")
        code = _run_command(args)
    flushed = _flush_stdout(args.command)
    return code if flushed is None or code != 0 else flushed


def _run_command(args) -> int:
    try:
        check_outputs_not_inputs(args._parser, args)
        return int(args._run(args) or 0)
    except UserError as e:
        _say(f"animesh {args.command}: {e}")
        return 2
    except KeyboardInterrupt:
        print(f"animesh {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except OSError as e:
        # The machine's answer, not our bug: a full disk, a name the file system refuses, a
        # folder removed while the command ran.
        where = f"{e.filename}" if e.filename else "the output"
        _say(f"animesh {args.command}: cannot write {where}: {e.strerror or e}" if e.errno in _WRITE_ERRNOS
             else f"animesh {args.command}: {where}: {e.strerror or e}")
        return 2
    except Exception as e:  # a bug, but the user still gets one line
        if os.environ.get("ANIMESH_DEBUG"):
            raise
        first = (str(e).splitlines() or [""])[0]
        _say(f"animesh {args.command}: internal error: {type(e).__name__}: {first} (set ANIMESH_DEBUG=1 for details)")
        return 1


if __name__ == "__main__":
    sys.exit(main())
