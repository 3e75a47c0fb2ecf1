"""Argument types of the commands: every value is checked once, where argparse parses it.

Each type is a small callable object (``type=finite_float(0, 1000)``) that returns the parsed
value or raises ``argparse.ArgumentTypeError`` with what was wrong, which the CLI prints as one
line with exit status 2 before any work starts. Numbers must be finite and inside a range;
where the work grows with a value (ticks, frames, pixels) the range has a documented ceiling,
and the product of several values is checked against a budget once they are all known
(:func:`check_budget`). Output paths are checked writable (a probe file is made and removed in
the folder that would hold them) before anything is computed.

The types also describe their domain (``kind`` and the fields each sets), so the fuzz harness
(``tests/support/fuzz_args.py``) can generate values from the parser's own definitions.
"""
from __future__ import annotations

import argparse
import ipaddress
import math
import os
import re
import tempfile

# Numbers as the help says: ASCII digits only, no spaces, no underscores ("1_0"), no other
# scripts' digits, which Python's int() and float() would all accept.
_INT = re.compile(r"[+-]?[0-9]+", re.ASCII)
_FLOAT = re.compile(r"[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?", re.ASCII)
MAX_NAME_BYTES = 255               # one file or folder name (ext4, xfs, btrfs, tmpfs)
MAX_PATH_BYTES = 4095              # a whole path (Linux PATH_MAX less the NUL)


def parse_int(text) -> int:
    """``text`` as a whole number written in ASCII digits; ValueError otherwise (also for more
    than 30 digits, which no option needs)."""
    s = str(text)
    if len(s) > 31 or not _INT.fullmatch(s):
        raise ValueError(s)
    return int(s, 10)


def parse_float(text) -> float:
    """``text`` as a decimal number written in ASCII (``inf`` and ``nan`` included, for the range
    check to refuse by name); ValueError otherwise."""
    s = str(text)
    if len(s) > 64 or not (_FLOAT.fullmatch(s) or s.lower().lstrip("+-") in ("inf", "infinity", "nan")):
        raise ValueError(s)
    return float(s)


def clip(text, limit: int = 60) -> str:
    """``text`` shortened to about ``limit`` characters for a message: a refusal names the bad
    value without echoing all of it."""
    s = str(text)
    if len(s) <= limit:
        return s
    return f"{s[:limit - 12]}…({len(s)} characters)"

from animesh.app.vmc_out import parse_address
from animesh.devices.routes import split_route
from animesh.engine.errors import UserError
from animesh.engine.limits import MAX_POSES
from animesh.scenes.loaders import BUILTIN_STREAMS, SCENES, parse_bind, split_fragment
from animesh.systems.matching.views import as_view

# Ceilings of work that grows with the arguments (README, "bad input").
MAX_POSE_SAMPLES = MAX_POSES      # ticks (or keys) × joints held in memory by replay and export
MAX_FRAME_BYTES = 1 << 30          # headless demo: frames × width × height × 3 bytes kept for the GIF
MAX_SIDE = 4096                    # pixels per side of a rendered image
MAX_TIMES = 10_000                 # times one `pose` call evaluates
MAX_SECONDS = 1e6                  # any time in seconds an argument names (11.6 days)


def _fail(text: str):
    return argparse.ArgumentTypeError(text)


class _Type:
    """Base of the argument types: ``kind`` names the domain for generators of test values."""

    kind = "text"

    def __repr__(self) -> str:  # argparse names the type in some messages
        return self.kind


class finite_float(_Type):
    """A finite float in [lo, hi] (``lo_open``: lo itself is refused). ``wall_clock``: the value
    is how long the command runs (a generator keeps such values small)."""

    kind = "float"

    def __init__(self, lo: float, hi: float, lo_open: bool = False, wall_clock: bool = False) -> None:
        self.lo, self.hi, self.lo_open, self.wall_clock = float(lo), float(hi), lo_open, wall_clock

    def range_text(self) -> str:
        if self.lo_open:
            return f"more than {self.lo:g} and at most {self.hi:g}"
        return f"from {self.lo:g} to {self.hi:g}"

    def __call__(self, text):
        try:
            v = parse_float(text)
        except (TypeError, ValueError):
            raise _fail(f"{clip(text)!r} is not a number") from None
        if not math.isfinite(v) or v < self.lo or (self.lo_open and v == self.lo) or v > self.hi:
            raise _fail(f"{text!r}: expected a finite number {self.range_text()}")
        return v


class integer(_Type):
    """An integer in [lo, hi]."""

    kind = "int"

    def __init__(self, lo: int, hi: int) -> None:
        self.lo, self.hi = int(lo), int(hi)

    def __call__(self, text):
        try:
            v = parse_int(text)
        except (TypeError, ValueError):
            raise _fail(f"{clip(text)!r} is not a whole number") from None
        if not self.lo <= v <= self.hi:
            raise _fail(f"{text!r}: expected a whole number from {self.lo} to {self.hi}")
        return v


class port(integer):
    """A UDP/TCP port: 1 to 65535, or 0 for any free port."""

    kind = "port"

    def __init__(self) -> None:
        super().__init__(0, 65535)


_LABEL = re.compile(r"^[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?$")


class host(_Type):
    """An IPv4 or IPv6 address or a host name (RFC 1123 labels, at most 253 characters); not
    looked up here (a name that does not resolve is the route's reported fault)."""

    kind = "host"

    def __call__(self, text):
        t = str(text).strip()
        try:
            ipaddress.ip_address(t)
            return t
        except ValueError:
            pass
        labels = t.rstrip(".").split(".")
        if not t or len(t) > 253 or not all(_LABEL.match(x) for x in labels) or labels[-1].isdigit():
            raise _fail(f"{text!r} is not an IP address or a host name")
        return t


class channel_order(_Type):
    """A BVH rotation order: X, Y and Z once each (ZXY, xyz …); returned in capitals."""

    kind = "channel_order"

    def __call__(self, text):
        t = str(text).strip().upper()
        if sorted(t) != ["X", "Y", "Z"]:
            raise _fail(f"{text!r}: name X, Y and Z once each, e.g. ZXY")
        return t


class image_size(_Type):
    """WIDTHxHEIGHT in pixels, at least 64x48, at most MAX_SIDE per side; returned as text."""

    kind = "size"
    lo, hi = (64, 48), (MAX_SIDE, MAX_SIDE)

    def __call__(self, text):
        parts = str(text).lower().split("x")
        try:
            w, h = (parse_int(v) for v in parts)
        except ValueError:
            raise _fail(f"{text!r}: expected WIDTHxHEIGHT, e.g. 480x360") from None
        if not (self.lo[0] <= w <= self.hi[0] and self.lo[1] <= h <= self.hi[1]):
            raise _fail(f"{text!r}: from 64x48 to {MAX_SIDE}x{MAX_SIDE} pixels")
        return f"{w}x{h}"


class times_list(_Type):
    """Comma-separated times in seconds, each finite in [0, MAX_SECONDS], at most MAX_TIMES of
    them; returned as the text (the command parses it)."""

    kind = "times"
    lo, hi = 0.0, MAX_SECONDS

    def __call__(self, text):
        items = [x for x in str(text).split(",") if x.strip()]
        if not items:
            raise _fail(f"{text!r}: expected comma-separated times in seconds, e.g. 0,0.5,1")
        if len(items) > MAX_TIMES:
            raise _fail(f"{len(items)} times: at most {MAX_TIMES} in one call")
        for x in items:
            try:
                v = parse_float(x.strip())
            except ValueError:
                raise _fail(f"{clip(x.strip())!r} is not a number") from None
            if not math.isfinite(v) or not self.lo <= v <= self.hi:
                raise _fail(f"time {x.strip()!r}: expected a finite number of seconds from 0 to {self.hi:g}")
        return str(text)


class input_spec(_Type):
    """A file to read, named as the loaders take it: a built-in name (``names``), a path, or
    ``PATH#FRAGMENT`` / ``PATH@FRAME`` (``at_frame``). The path must be an existing file;
    ``role`` says what it is for ("stream", "target", "project", "ops", "motion")."""

    kind = "input"

    def __init__(self, role: str, names: tuple[str, ...] = (), at_frame: bool = False,
                 rewritten: bool = False) -> None:
        self.role, self.names, self.at_frame = role, tuple(names), at_frame
        # rewritten: the command may write its result over this input on purpose (``edit P --out
        # P``: the project replaced whole, atomically); other outputs still may not.
        self.rewritten = rewritten

    def path_of(self, text) -> str | None:
        """The file a (checked) value names, or None for a built-in name."""
        t = str(text)
        if t in self.names:
            return None
        path = t
        if self.at_frame and "@" in t and not os.path.exists(t):
            path = t.rpartition("@")[0]
            if path in self.names:
                return None
        return split_fragment(path)[0]

    def __call__(self, text):
        t = str(text)
        if t in self.names:
            return t
        path = self.path_of(t)
        if path is None:
            return t
        if not path:
            raise _fail(f"{clip(text)!r}: expected a file name")
        _check_path_length(path)
        if not os.path.exists(path):
            extra = f" or built-in name ({', '.join(self.names)})" if self.names else ""
            raise _fail(f"{path}: no such file{extra}")
        if not os.path.isfile(path):
            raise _fail(f"{path}: not a regular file")
        return t


class input_dir(_Type):
    """An existing folder to read from."""

    kind = "input_dir"

    def __call__(self, text):
        t = str(text)
        if not t or not os.path.isdir(t):
            raise _fail(f"{t!r}: no such folder")
        return t


def _check_path_length(path: str) -> None:
    """Names the file system would refuse with ENAMETOOLONG, refused here in one line."""
    raw = os.fsencode(path)
    if len(raw) > MAX_PATH_BYTES:
        raise _fail(f"{clip(path)}: the path is {len(raw)} bytes long, over the limit of {MAX_PATH_BYTES}")
    longest = max(raw.split(b"/"), key=len, default=b"")
    if len(longest) > MAX_NAME_BYTES:
        raise _fail(f"{clip(path)}: a name in the path is {len(longest)} bytes long, "
                    f"over the limit of {MAX_NAME_BYTES}")


def _existing_ancestor(path: str) -> str:
    d = os.path.dirname(os.path.abspath(path))
    while not os.path.exists(d):
        d = os.path.dirname(d)
    return d


def _probe_writable(folder: str, what: str) -> None:
    """Make and remove a file in ``folder``: the one test of writability that also holds for
    root, read-only mounts and pseudo file systems."""
    if not os.path.isdir(folder):
        raise _fail(f"{what}: {folder} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".animesh-probe-", dir=folder)
    except OSError as e:
        raise _fail(f"{what}: cannot write in {folder}: {e.strerror or e}") from None
    os.close(fd)
    os.unlink(probe)


class output_file(_Type):
    """A file to write: its suffix one of ``suffixes`` (any when empty), not an existing folder,
    and its folder writable. ``new_folder``: the folder may be missing (saving makes it), then
    the nearest existing one above must be writable."""

    kind = "output"

    def __init__(self, *suffixes: str, new_folder: bool = False) -> None:
        self.suffixes = tuple(s.lower() for s in suffixes)
        self.new_folder = new_folder

    def __call__(self, text):
        t = str(text)
        if not t or t.endswith(os.sep):
            raise _fail(f"{clip(text)!r}: expected a file name")
        _check_path_length(t)
        if self.suffixes and not t.lower().endswith(self.suffixes):
            raise _fail(f"{t}: the file name must end in {' or '.join(self.suffixes)}")
        if os.path.isdir(t):
            raise _fail(f"{t}: is a folder, expected a file name")
        if os.path.exists(t) and not os.path.isfile(t):
            raise _fail(f"{t}: exists and is not a regular file")
        folder = os.path.dirname(os.path.abspath(t))
        if not self.new_folder and not os.path.isdir(folder):
            raise _fail(f"{t}: folder {folder} does not exist")
        _probe_writable(_existing_ancestor(t), t)
        return t


class output_dir(_Type):
    """A folder to write into: an existing writable folder, or a new one whose nearest
    existing parent is a writable folder. ``writes``: the names the command writes in it (so an
    input among them is refused before any work)."""

    kind = "output_dir"

    def __init__(self, writes: tuple[str, ...] = ()) -> None:
        self.writes = tuple(writes)

    def __call__(self, text):
        t = str(text)
        if not t:
            raise _fail("expected a folder name")
        _check_path_length(t)
        if os.path.exists(t):
            if not os.path.isdir(t):
                raise _fail(f"{t}: is a file, expected a folder")
            _probe_writable(t, t)
        else:
            _probe_writable(_existing_ancestor(os.path.join(t, "x")), t)
        return t


class bind_pair(_Type):
    """``SRC,JOINTS=TGT,JOINTS`` (each side at least two joint names); returned as the text."""

    kind = "bind"

    def __call__(self, text):
        try:
            parse_bind(str(text))
        except UserError as e:  # argparse names the option already
            raise _fail(str(e).removeprefix("--bind ")) from None
        return str(text)


class route(_Type):
    """A device route name (``animesh devices`` lists them), with its argument where it takes one."""

    kind = "route"

    def __call__(self, text):
        try:
            split_route(str(text))
        except UserError as e:
            raise _fail(str(e)) from None
        return str(text)


class host_port(_Type):
    """``HOST:PORT``: a host as :class:`host` takes it and a port from 1 to 65535."""

    kind = "host_port"

    def __call__(self, text):
        try:
            h, _ = parse_address(str(text))
        except UserError as e:
            raise _fail(str(e)) from None
        host()(h)
        return str(text)


class one_of_list(_Type):
    """Comma-separated names, each one of ``names``; returned as the text."""

    kind = "names"

    def __init__(self, names) -> None:
        self.names = tuple(names)

    def __call__(self, text):
        got = [x.strip() for x in str(text).split(",") if x.strip()]
        bad = [x for x in got if x not in self.names]
        if not got or bad:
            raise _fail(f"{text!r}: expected comma-separated names from {', '.join(self.names)}")
        return str(text)


class view(_Type):
    """A camera direction for matching: ``auto``, a name (front, back, side, top) or ``X,Y,Z``
    (finite, not all zero); returned as the text."""

    kind = "view"

    def __call__(self, text):
        if str(text).strip().lower() == "auto":
            return str(text)
        try:
            as_view(str(text))
        except UserError as e:
            raise _fail(str(e)) from None
        return str(text)


class joint_names(_Type):
    """Comma-separated joint names (at least one; whether they exist is checked against the
    file they name); returned as the text."""

    kind = "joints"

    def __call__(self, text):
        if not [x for x in str(text).split(",") if x.strip()]:
            raise _fail(f"{text!r}: expected comma-separated joint names")
        return str(text)


def _same_file(a: str, b: str) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_outputs_not_inputs(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """UserError when an output the arguments name is one of their inputs (the same path, or the
    same file through a link): a command never writes over what it reads."""
    inputs, outputs = [], []
    for action in parser._actions:
        value = getattr(args, action.dest, None)
        if value is None or not isinstance(action.type, (input_spec, output_file, output_dir)):
            continue
        for v in value if isinstance(value, list) else [value]:
            if isinstance(action.type, input_spec):
                path = action.type.path_of(v)
                if path and not action.type.rewritten:
                    inputs.append((action, path))
            elif isinstance(action.type, output_file):
                outputs.append((action, str(v)))
            else:
                outputs.extend((action, os.path.join(str(v), name)) for name in action.type.writes)
    for out_action, out in outputs:
        for in_action, src in inputs:
            if _same_file(out, src):
                where = "/".join(out_action.option_strings) or out_action.dest
                what = "/".join(in_action.option_strings) or in_action.dest
                raise UserError(f"{where} {clip(out)}: that is the input {what} {clip(src)}; "
                                "writing it would destroy the input (choose another name)")


def check_budget(count: int, per: int, limit: int, what: str, advice: str) -> None:
    """UserError when ``count × per`` exceeds ``limit``: work that grows with the arguments
    (ticks × joints, frames × pixels) is refused before it starts, naming what to change."""
    if int(count) * max(int(per), 1) > limit:
        raise UserError(f"{what}: {int(count)} × {int(per)} is over the limit of {limit} ({advice})")


STREAM_NAMES = tuple(BUILTIN_STREAMS)
TARGET_NAMES = tuple(SCENES)
