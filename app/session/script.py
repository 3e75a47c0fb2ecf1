"""Session scripts: a JSON list of ``{"t": seconds, "do": NAME, ...arguments}``, checked whole
before anything runs, so a malformed script is refused with one line naming the entry.

Every command a person can give a session is listed in :data:`COMMANDS` with its arguments;
the studio and the kiosk issue the same commands, which is why any session replays headless.
An ``edit`` entry carries the fields of an ``animesh edit`` operation inline (``"op"`` and the
op's own fields); those are checked when the edit is applied, like any edit.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

from animesh.app.argtypes import clip
from animesh.engine.errors import UserError
from animesh.engine.fileio import read_json
from animesh.engine.limits import MAX_EDITS_PER_RUN, MAX_EXPORT_KEYS, MAX_ITEMS
from animesh.systems.matching.views import as_view

# A session runs at most this long (simulated seconds): a script entry past it is refused
# rather than running for ever.
MAX_SCRIPT_SECONDS = 24 * 3600.0

_STR, _NUM, _INT, _BOOL, _LIST, _ANY = "a string", "a number", "an integer", "true or false", "a list", "a value"
# The argument kinds, for command tables that extend COMMANDS (the kiosk's).
STRING, NUMBER, INTEGER, BOOLEAN, LIST, ANY = _STR, _NUM, _INT, _BOOL, _LIST, _ANY

# command → {argument: (kind, required)}
COMMANDS: dict[str, dict[str, tuple[str, bool]]] = {
    "load": {"target": (_STR, True)},
    "add": {"target": (_STR, True), "part": (_STR, False), "as": (_STR, False)},
    "source": {"stream": (_STR, False), "device": (_STR, False), "loop": (_BOOL, False),
               "listen": (_STR, False), "port": (_INT, False), "root_motion": (_STR, False)},
    "match": {"view": (_ANY, False), "source_joints": (_LIST, False), "extend": (_BOOL, False),
              "top": (_INT, False), "mirror": (_BOOL, False)},
    "cycle": {"by": (_INT, False)},
    "select": {"candidate": (_INT, False), "extend": (_BOOL, False)},
    "bind": {"pairs": (_LIST, True), "flip_y": (_BOOL, False)},
    "release": {"part": (_STR, False)},
    "symmetry": {"part": (_STR, True), "phase": (_NUM, False)},
    "root_motion": {"mode": (_STR, True)},
    "record_start": {},
    "record_stop": {},
    "play": {},
    "pause": {},
    "seek": {"t_timeline": (_NUM, True)},
    "loop": {"on": (_BOOL, True)},
    "edit": None,  # the op's own fields, checked by the op
    "undo": {},
    "redo": {},
    "save": {"path": (_STR, True)},
    "export": {"path": (_STR, True), "fps": (_NUM, False), "duration": (_NUM, False)},
    "end": {},
}


# The numbers a command takes, each within what the work it starts can hold.
RANGES: dict[tuple[str, str], tuple[float, float]] = {
    ("source", "port"): (0, 65535),
    ("match", "top"): (1, 1000),
    ("cycle", "by"): (-1000, 1000),
    ("select", "candidate"): (0, 1000),
    ("seek", "t_timeline"): (0.0, MAX_SCRIPT_SECONDS),
    ("export", "fps"): (0.01, 1000.0),
    ("export", "duration"): (0.0, MAX_SCRIPT_SECONDS),
}


@dataclass
class Command:
    """One script entry: when (``t`` seconds of session time), what, and its arguments."""

    t: float
    do: str
    args: dict = field(default_factory=dict)
    index: int = -1

    def to_json(self) -> dict:
        return {"t": self.t, "do": self.do, **self.args}


def _kind_ok(kind: str, v) -> bool:
    if kind == _STR:
        return isinstance(v, str) and v != ""
    if kind == _NUM:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if kind == _INT:
        return isinstance(v, int) and not isinstance(v, bool)
    if kind == _BOOL:
        return isinstance(v, bool)
    if kind == _LIST:
        return isinstance(v, list)
    return True


def check_command(do, args: dict, where: str = "command", commands: dict | None = None) -> None:
    """Refuse an unknown command, an unknown or missing argument, or one of the wrong kind.
    ``commands``: the table to check against (default :data:`COMMANDS`)."""
    commands = COMMANDS if commands is None else commands
    if not isinstance(do, str) or do not in commands:
        raise UserError(f"{where}: unknown command {do!r} (commands: {', '.join(commands)})")
    spec = commands[do]
    if spec is None:
        if not isinstance(args.get("op"), str):
            raise UserError(f"{where}: edit needs \"op\" (an operation of animesh edit, e.g. \"cut\")")
        return
    for k, v in args.items():
        if k not in spec:
            raise UserError(f"{where}: {do} has no argument {k!r}"
                            + (f" (arguments: {', '.join(spec)})" if spec else " (it takes none)"))
        if not _kind_ok(spec[k][0], v):
            raise UserError(f"{where}: {do} {k} must be {spec[k][0]}, got {clip(repr(v))}")
        rng = RANGES.get((do, k))
        if rng is not None and not rng[0] <= v <= rng[1]:
            raise UserError(f"{where}: {do} {k} = {clip(repr(v))} is outside {rng[0]:g} .. {rng[1]:g}")
    for k, (_, required) in spec.items():
        if required and k not in args:
            raise UserError(f"{where}: {do} needs {k!r}")
    if do == "source" and ("stream" in args) == ("device" in args):
        raise UserError(f"{where}: source needs exactly one of \"stream\" and \"device\"")
    if do == "bind" and not (args["pairs"] and all(isinstance(p, str) for p in args["pairs"])):
        raise UserError(f"{where}: bind pairs must be a non-empty list of \"SRC,..=TGT,..\" strings")
    if do == "match" and "view" in args and not (isinstance(args["view"], str) and args["view"].strip().lower() == "auto"):
        try:
            as_view(args["view"])
        except UserError as e:
            raise UserError(f"{where}: {e}") from None
    if do == "export" and args.get("fps", 30.0) * args.get("duration", 0.0) > MAX_EXPORT_KEYS:
        raise UserError(f"{where}: export of {args['duration']:g} s at {args.get('fps', 30.0):g} fps is over "
                        f"{MAX_EXPORT_KEYS} keys: lower fps or duration")
    if do == "match" and "source_joints" in args and not all(isinstance(n, str) for n in args["source_joints"]):
        raise UserError(f"{where}: match source_joints must be a list of joint names")


def parse_script(entries, where: str = "script", commands: dict | None = None) -> list[Command]:
    """The commands of a script (a JSON list), in order; raises UserError naming the first bad
    entry. Times must be finite, ≥ 0, not decreasing and at most MAX_SCRIPT_SECONDS.
    ``commands``: the command table (default :data:`COMMANDS`)."""
    if not isinstance(entries, list):
        raise UserError(f"{where}: a session script is a JSON list of {{\"t\": seconds, \"do\": command, ...}}")
    if len(entries) > MAX_ITEMS:
        raise UserError(f"{where}: {len(entries)} entries, over the limit of {MAX_ITEMS}")
    edits = sum(1 for e in entries if isinstance(e, dict) and e.get("do") == "edit")
    if edits > MAX_EDITS_PER_RUN:
        raise UserError(f"{where}: {edits} edit entries, over the limit of {MAX_EDITS_PER_RUN}")
    out: list[Command] = []
    last = 0.0
    for i, e in enumerate(entries):
        at = f"{where}: entry {i}"
        if not isinstance(e, dict):
            raise UserError(f"{at}: expected an object {{\"t\": seconds, \"do\": command, ...}}, got {type(e).__name__}")
        if "do" not in e:
            raise UserError(f"{at}: missing \"do\" (the command)")
        t = e.get("t")
        if not _kind_ok(_NUM, t):
            raise UserError(f"{at}: \"t\" must be a finite number of seconds, got {t!r}")
        t = float(t)
        if t < 0 or t > MAX_SCRIPT_SECONDS:
            raise UserError(f"{at}: \"t\" = {t:g} is outside 0 .. {MAX_SCRIPT_SECONDS:g} s")
        if t < last:
            raise UserError(f"{at}: \"t\" = {t:g} comes before the entry above it ({last:g}): entries run in time order")
        last = t
        args = {k: v for k, v in e.items() if k not in ("t", "do")}
        check_command(e["do"], args, at + f" ({e['do']})" if isinstance(e["do"], str) else at, commands)
        out.append(Command(t, e["do"], args, i))
    return out


LOGGED = ("tick", "ok", "result", "error")  # what a session log adds to each command


def read_script(path) -> list[Command]:
    """The commands of a script file: a JSON list (a script, or a studio's
    ``session-script.json``) or a session log (``session-log.json``, an object whose
    ``entries`` are the commands with their ticks and results: the commands are replayed)."""
    data = read_json(path, "a session script is a JSON list of commands, or a session log")
    if isinstance(data, dict) and isinstance(data.get("entries"), list):
        data = [{k: v for k, v in e.items() if k not in LOGGED} for e in data["entries"]
                if isinstance(e, dict) and "t" in e]
    return parse_script(data, str(path))


def under_folder(commands: list[Command], folder: str,
                 reserved=("session.animesh", "session-log.json", "autosave.animesh")) -> tuple[list[Command], dict[str, str]]:
    """The commands with every ``save`` and ``export`` writing into ``folder`` (the file's own
    name; different paths with one name numbered), so replaying a session someone saved with
    absolute paths writes nothing outside ``--out``. Returns the commands and {script path:
    path written}. The ``reserved`` names (what the replay itself writes there) are not used."""
    moved: dict[str, str] = {}
    taken = {os.path.join(folder, r) for r in reserved}
    out = []
    for c in commands:
        if c.do in ("save", "export") and isinstance(c.args.get("path"), str):
            old = c.args["path"]
            if old not in moved:
                stem, ext = os.path.splitext(os.path.basename(old) or "file")
                new, n = os.path.join(folder, stem + ext), 1
                while new in taken:
                    n += 1
                    new = os.path.join(folder, f"{stem}-{n}{ext}")
                moved[old] = new
                taken.add(new)
            c = Command(c.t, c.do, dict(c.args, path=moved[old]), c.index)
        out.append(c)
    return out, moved
