"""The kiosk's configuration: a TOML file (read with the standard library's ``tomllib``).

Every key is declared once in :data:`SECTIONS` (plain tables) and :data:`TABLES` (arrays of
tables: ``[[device]]``, ``[[creature]]``) with its kind, its default and one line of help;
``docs/kiosk.md`` is made from the same declarations (:func:`reference_markdown`, a test keeps
them equal). :func:`load_config` refuses an unknown key or a bad value with one line naming
the file, the table and the key (a UserError: the CLI prints it and exits 2), before anything
starts.
"""
from __future__ import annotations

import fnmatch
import math
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable

from animesh.devices.body_units import AUTO, UNITS
from animesh.devices.routes import split_route, with_units
from animesh.engine.errors import UserError
from animesh.scenes.loaders import SCENES

BODY_PARTS = ("arms", "legs", "upper_body", "hands", "all")
GESTURES = ("raise_both_hands", "step_sideways", "none")
# Key names the exit chord may use besides letters, digits and F1..F12.
NAMED_KEYS = ("escape", "end", "home", "delete", "backspace", "space", "tab", "return", "insert", "pause",
              "pageup", "pagedown")
MODIFIERS = ("ctrl", "shift", "alt", "super")
DEFAULT_COLOURS = ["#2f7dff", "#2fd05a", "#e040c8", "#ffd400", "#00d0e0", "#8a5cff"]


@dataclass(frozen=True)
class Key:
    """One configuration key: ``kind`` names the check (see :data:`_CHECKS`), ``default`` is
    used when the key is absent (None: "not set", see the help), ``help`` one line."""

    name: str
    kind: str
    default: Any
    help: str


def _number(lo: float | None = None, hi: float | None = None, open_lo: bool = True):
    def check(v):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return None, "a finite number"
        if lo is not None and (v <= lo if open_lo else v < lo):
            return None, f"a number {'>' if open_lo else '>='} {lo:g}"
        if hi is not None and v > hi:
            return None, f"a number <= {hi:g}"
        return float(v), ""
    return check


def _integer(lo: int, hi: int):
    def check(v):
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            return None, f"an integer from {lo} to {hi}"
        return int(v), ""
    return check


def _bool(v):
    return (v, "") if isinstance(v, bool) else (None, "true or false")


def _string(v):
    return (v, "") if isinstance(v, str) else (None, "a string")


def _choice(options):
    def check(v):
        return (v, "") if v in options else (None, "one of " + ", ".join(f'"{o}"' for o in options))
    return check


def _strings(v):
    if isinstance(v, list) and all(isinstance(s, str) and s for s in v):
        return list(v), ""
    return None, "a list of non-empty strings"


def _colours(v):
    if isinstance(v, list) and v and all(isinstance(s, str) and re.fullmatch(r"#[0-9a-fA-F]{6}", s) for s in v):
        return [tuple(int(s[i:i + 2], 16) for i in (1, 3, 5)) for s in v], ""
    return None, 'a non-empty list of "#rrggbb" colours'


def _address(v):
    if v == "":
        return None, ""
    m = re.fullmatch(r"(\[?[0-9A-Za-z.:-]+?\]?):(\d{1,5})", v) if isinstance(v, str) else None
    if m is None or not 0 < int(m.group(2)) < 65536:
        return None, '"HOST:PORT" (a port from 1 to 65535), or "" for none'
    return (m.group(1).strip("[]"), int(m.group(2))), ""


def parse_chord(text: str) -> tuple[frozenset, str]:
    """``"ctrl+shift+q"`` → ({"ctrl", "shift"}, "q"); raises ValueError naming what is wrong."""
    parts = [p.strip().lower() for p in str(text).split("+")]
    if not parts or any(not p for p in parts):
        raise ValueError("write it as modifiers and one key joined by +, e.g. \"ctrl+shift+q\"")
    *mods, key = parts
    bad = [m for m in mods if m not in MODIFIERS]
    if bad:
        raise ValueError(f"{bad[0]!r} is not a modifier ({', '.join(MODIFIERS)})")
    if not mods:
        raise ValueError("needs at least one modifier, so a visitor cannot press it by chance")
    if not (re.fullmatch(r"[a-z0-9]", key) or re.fullmatch(r"f([1-9]|1[0-2])", key) or key in NAMED_KEYS):
        raise ValueError(f"{key!r} is not a key (a letter, a digit, F1..F12 or {', '.join(NAMED_KEYS)})")
    return frozenset(mods), key


def _chord(v):
    if not isinstance(v, str):
        return None, 'a key chord such as "ctrl+shift+q"'
    try:
        parse_chord(v)
    except ValueError as e:
        return None, f'a key chord such as "ctrl+shift+q" ({e})'
    return v, ""


def _route(v):
    if not isinstance(v, str) or not v:
        return None, "a device route (see `animesh devices`)"
    try:
        split_route(v)
    except UserError as e:
        return None, f"a device route ({e})"
    return v, ""


def _target(v):
    if not isinstance(v, str) or not v:
        return None, "a built-in creature name, a .glb/.gltf or an .animesh file"
    if v in SCENES:
        return v, ""
    if Path(v).suffix.lower() not in (".glb", ".gltf", ".animesh"):
        return None, f"a built-in creature ({', '.join(SCENES)}), a .glb/.gltf or an .animesh file"
    return v, ""


def _drive(v):
    what = f"a table of body part = [joint name patterns] (body parts: {', '.join(BODY_PARTS)})"
    if not isinstance(v, dict) or not v:
        return None, what
    out = {}
    for part, patterns in v.items():
        if part not in BODY_PARTS:
            return None, f"{what}; {part!r} is not a body part"
        pats, _ = _strings(patterns)
        if not pats:
            return None, f"{what}; {part} needs a non-empty list of patterns"
        out[part] = pats
    return out, ""


_CHECKS: dict[str, Callable] = {
    "seconds": _number(0.0), "seconds0": _number(0.0, open_lo=False), "metres": _number(0.0),
    "bool": _bool, "string": _string, "strings": _strings, "colours": _colours, "address": _address,
    "chord": _chord, "route": _route, "target": _target, "drive": _drive,
    "performers": _integer(1, 6), "fps": _number(1.0, 240.0, open_lo=False), "pixels": _integer(160, 7680),
    "bytes": _integer(10_000, 10**9), "backups": _integer(1, 50), "takes": _integer(1, 1000),
    "port": _integer(1, 65535), "gesture": _choice(GESTURES), "units": _choice(UNITS + (AUTO,)),
    "stall": _number(0.0, 600.0), "drawings": _integer(1, 6), "root_motion": _choice(("scale", "copy", "off")),
    "heights": _number(0.0, 20.0, open_lo=False),
}

SECTIONS: dict[str, list[Key]] = {
    "kiosk": [
        Key("performers", "performers", 2, "at most this many children perform at once (1 to 6)"),
        Key("dwell_seconds", "seconds", 1.0,
            "holding still this long selects the highlighted part (a ring counts down)"),
        Key("still_metres", "metres", 0.12,
            "still means every joint the highlighted part binds stays within this of the middle of where "
            "it rests (measured from the pelvis, so a child's sway is still)"),
        Key("steady_seconds", "seconds0", 1.5,
            "a child who cannot keep still but keeps the same part highlighted this long is given it "
            "(0: only holding still selects)"),
        Key("cycle_gesture", "gesture", "raise_both_hands",
            "the gesture that skips to the next part: raise_both_hands, step_sideways or none"),
        Key("step_metres", "metres", 0.35, "how far a sideways step goes (cycle_gesture = step_sideways)"),
        Key("grace_seconds", "seconds", 2.0, "a performer not seen for this long gives their part back"),
        Key("attract_after_seconds", "seconds", 8.0, "nobody seen for this long: back to attract mode"),
        Key("come_closer_after_seconds", "seconds", 1.0,
            "a body seen but not tracked well for this long shows the \"come closer\" picture"),
        Key("far_metres", "metres", None,
            "a body further from the sensor than this is too far to play (not set: the device's range, see below)"),
        Key("near_metres", "metres", None,
            "a body closer to the sensor than this is too near to be seen whole (not set: the device's range)"),
        Key("record", "bool", False, "keep each performance as a take, played in attract mode (never raw capture)"),
        Key("keep_takes", "takes", 10, "with record: at most this many visitor takes per creature (the oldest go)"),
        Key("take_seconds", "seconds", 30.0, "with record: a take ends after this long (the child plays on)"),
        Key("state_dir", "string", "~/.local/state/animesh-kiosk",
            "the kiosk's folder: logs, the run record, recorded takes (made if missing)"),
        Key("colours", "colours", DEFAULT_COLOURS, "the performers' colours, in the order they are handed out"),
    ],
    "screen": [
        Key("fullscreen", "bool", True,
            "fill the screen, no decorations, no cursor (false: a window, for trying it out)"),
        Key("width", "pixels", 1280, "the picture is drawn this wide and scaled to the screen"),
        Key("height", "pixels", 720, "the picture is drawn this high"),
        Key("fps", "fps", 30.0, "frames per second drawn"),
        Key("exit_keys", "chord", "ctrl+shift+q", "the only way to quit: modifiers and one key"),
        Key("invitation", "string", "Come and play!",
            "the line under the attract picture (\"\" for the picture alone)"),
    ],
    "status": [
        Key("listen", "address", "127.0.0.1:8377", "the status endpoint (HTTP JSON, GET /status); \"\" turns it off"),
    ],
    "audience": [
        Key("listen", "address", "", "the audience view for browsers (HTTP and WebSocket, docs/audience.md); "
            "\"\" (the default) turns it off"),
    ],
    "log": [
        Key("file", "string", "kiosk.log", "the error log, in state_dir unless absolute"),
        Key("max_bytes", "bytes", 1_000_000, "each log file is rotated at this size"),
        Key("backups", "backups", 3,
            "rotated files kept per log: the logs never exceed (backups + 1) x max_bytes each"),
    ],
    "draw": [
        Key("enabled", "bool", False, "the drawing station: attract mode offers a button to draw a creature with a "
                                      "finger or the mouse (one closed outline per part), which then joins the stage"),
        Key("timeout_seconds", "seconds", 45.0, "the drawing screen goes back to attract mode after this long untouched"),
        Key("keep", "drawings", 2, "drawn creatures on the stage at once, kept for the day (the oldest goes)"),
        Key("drive", "drive", {"arms": ["part*"]}, "what a child's body may drive on a drawn creature (as [[creature]] "
                                                   "drive): the parts drawn after the body, part1_*, part2_*..."),
    ],
    "stage": [
        Key("root_motion", "root_motion", "scale",
            "a child's walking moves the creature they drive (the first child on it): scale (by the ratio of "
            "hip heights), copy, or off; the attract stream plays on the spot"),
        Key("half_width", "heights", 0.5,
            "the stage box: the creature travels at most this many of its own heights left, right, toward and "
            "away from where it rests, and stops at the edge (0: it stays put, at most 20)"),
    ],
    "watchdog": [
        Key("stall_seconds", "stall", 2.0,
            "a frame loop stopped this long exits with status 3 (the service restarts it; at most 600)"),
    ],
}

TABLES: dict[str, list[Key]] = {
    "device": [
        Key("route", "route", "osceleton",
            "a device route: osceleton, kinectv2-osc, nimate, leap, vmc, serial:PATH, ..."),
        Key("port", "port", None, "the port to listen on or connect to (not set: the route's own)"),
        Key("listen", "string", "127.0.0.1", "the address a listener binds"),
        Key("units", "units", AUTO, "what a Kinect bridge's numbers are: m, cm, mm, normalised, or auto "
                                    "(worked out from the first frames; see docs/devices.md)"),
        Key("nap_after_seconds", "seconds0", 3.0,
            "a bridge that goes silent while a child stands mid-view is taken as stopped after this long (0: never)"),
        Key("reconnect_seconds", "seconds", 5.0, "a route that is down is opened again this often, for ever"),
    ],
    "creature": [
        Key("target", "target", "squid", "a built-in creature (squid), a .glb/.gltf or an .animesh file"),
        Key("name", "string", "", "its name in logs and the status (default: the file's stem)"),
        Key("performers", "performers", 2, "how many children may share it, each on a part of their own"),
        Key("drive", "drive", {"arms": ["*"]},
            "body part = [joint name patterns it may drive]; parts: arms, legs, upper_body, hands, all"),
        Key("extend", "bool", False, "carry a chosen chain on to a leaf (paper Figure 5 right) instead of stopping"),
        Key("attract_stream", "string", "walk",
            "what it plays in attract mode when it has no takes (a stream as for `animesh replay`; \"\" for none)"),
        Key("attract_bind", "strings", [], "SRC=TGT chains for the attract stream (none: its default bindings, "
                                           "else the best match)"),
    ],
}
TABLE_DEFAULTS = {"device": [{}], "creature": [{}]}


def _fill(where: str, keys: list[Key], given, path: str) -> SimpleNamespace:
    if not isinstance(given, dict):
        raise UserError(f"{path}: {where} must be a table")
    known = {k.name: k for k in keys}
    for name in given:
        if name not in known:
            close = fnmatch.filter(known, f"*{name[:4]}*") if len(name) >= 4 else []
            hint = f"; did you mean {close[0]!r}?" if close else f" (keys: {', '.join(known)})"
            raise UserError(f"{path}: {where} unknown key {name!r}{hint}")
    out = {}
    for k in keys:
        if k.name not in given:
            out[k.name] = _CHECKS[k.kind](k.default)[0] if k.default is not None else None
            continue
        value, want = _CHECKS[k.kind](given[k.name])
        if value is None and want:
            raise UserError(f"{path}: {where} {k.name} must be {want}, got {given[k.name]!r}")
        out[k.name] = value
    return SimpleNamespace(**out)


def load_config(path) -> SimpleNamespace:
    """The configuration in ``path``: a namespace per table (``cfg.kiosk.dwell_seconds``), lists
    ``cfg.devices`` and ``cfg.creatures``, ``cfg.path`` and ``cfg.state_dir`` (expanded, absolute).
    Raises UserError (one line) for a missing or malformed file, an unknown key or a bad value."""
    path = str(path)
    if not os.path.isfile(path):
        raise UserError(f"{path}: no such config file")
    try:
        with open(path, "rb") as f:
            raw = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise UserError(f"{path}: not valid TOML: {e}") from None
    except RecursionError:  # tomllib nests a call per level of [[[...]]] or {a = {b = ...}}
        raise UserError(f"{path}: not valid TOML: values nested too deeply") from None
    except (OSError, UnicodeDecodeError) as e:
        raise UserError(f"{path}: cannot read it: {e}") from None
    return config_from_dict(raw, path)


def config_from_dict(raw: dict, path: str = "kiosk.toml") -> SimpleNamespace:
    """As :func:`load_config`, from a parsed TOML document (tests, defaults)."""
    known = set(SECTIONS) | set(TABLES)
    for name, value in raw.items():
        if name not in known:
            raise UserError(f"{path}: unknown table [{name}] (tables: {', '.join(f'[{k}]' for k in SECTIONS)}, "
                            f"{', '.join(f'[[{k}]]' for k in TABLES)})")
        if name in TABLES and not isinstance(value, list):
            raise UserError(f"{path}: {name} must be an array of tables: write [[{name}]]")
    # An empty file is every default: --check and the log say so out loud.
    cfg = SimpleNamespace(path=path, empty=not raw)
    for name, keys in SECTIONS.items():
        setattr(cfg, name, _fill(f"[{name}]", keys, raw.get(name, {}), path))
    for name, keys in TABLES.items():
        rows = raw.get(name, TABLE_DEFAULTS[name])
        if not rows:
            raise UserError(f"{path}: at least one [[{name}]] is needed")
        setattr(cfg, name + "s", [_fill(f"[[{name}]] {i + 1}", keys, r, path) for i, r in enumerate(rows)])
    _check_whole(cfg, path)
    return cfg


def _check_whole(cfg, path: str) -> None:
    """What no single key can say: creature names, their files, the performers they can hold."""
    base = os.path.dirname(os.path.abspath(path))
    for i, d in enumerate(cfg.devices):
        if d.units != AUTO:  # the route's own option, so every route user reads the same units
            try:
                d.route = with_units(d.route, d.units)
            except (UserError, ValueError) as e:
                raise UserError(f"{path}: [[device]] {i + 1} units: {e}") from None
    cfg.state_dir = os.path.abspath(os.path.expanduser(cfg.kiosk.state_dir))
    names = set()
    for i, c in enumerate(cfg.creatures):
        if c.target not in SCENES:
            if not os.path.isabs(c.target):
                c.target = os.path.join(base, c.target)
            if not os.path.isfile(c.target):
                raise UserError(f"{path}: [[creature]] {i + 1} target: no such file {c.target}")
        c.name = c.name or (c.target if c.target in SCENES else Path(c.target).stem)
        if c.name in names:
            raise UserError(f"{path}: [[creature]] {i + 1} name {c.name!r} is used twice: give each a name")
        names.add(c.name)
        for b in c.attract_bind:
            if b.count("=") != 1:
                raise UserError(f"{path}: [[creature]] {i + 1} attract_bind {b!r}: expected SRC,..=TGT,..")
    if len(cfg.kiosk.colours) < cfg.kiosk.performers:
        raise UserError(f"{path}: [kiosk] colours has {len(cfg.kiosk.colours)} colours for "
                        f"{cfg.kiosk.performers} performers: give at least one per performer")
    k = cfg.kiosk
    if k.near_metres is not None and k.far_metres is not None and k.near_metres >= k.far_metres:
        raise UserError(f"{path}: [kiosk] near_metres {k.near_metres:g} must be less than far_metres {k.far_metres:g}")
    if not os.path.isabs(cfg.log.file):
        cfg.log.file = os.path.join(cfg.state_dir, cfg.log.file)


def _literal(v) -> str:
    """A default as it is written in TOML."""
    if v is None:
        return "(not set)"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(_literal(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_literal(x)}" for k, x in v.items()) + " }"
    if isinstance(v, int) and v >= 10_000:
        return f"{v:_}"
    return repr(v)


def reference_markdown() -> str:
    """The key reference of docs/kiosk.md: one table per TOML table, every key with its default."""
    out = []
    for name, keys in list(SECTIONS.items()) + list(TABLES.items()):
        head = f"[[{name}]]" if name in TABLES else f"[{name}]"
        out += [f"#### `{head}`", "", "| key | default | what it does |", "|---|---|---|"]
        out += [f"| `{k.name}` | `{_literal(k.default)}` | {k.help} |" for k in keys]
        out.append("")
    return "\n".join(out)


def example_toml() -> str:
    """A config with every key at its default (what ``animesh kiosk --print-config`` writes)."""
    lines = ["# animesh kiosk configuration: every key at its default (docs/kiosk.md says what each does)", ""]
    for name, keys in list(SECTIONS.items()) + list(TABLES.items()):
        lines.append(f"[[{name}]]" if name in TABLES else f"[{name}]")
        for k in keys:
            if k.default is None:
                lines.append(f"# {k.name} = ...   # {k.help}")
            else:
                lines.append(f"{k.name} = {_literal(k.default)}")
        lines.append("")
    return "\n".join(lines)
