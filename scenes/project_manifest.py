"""The shape of a project's ``manifest.json`` (see :mod:`scenes.project`), checked before any of
it is used: every field's JSON type, whole numbers and finite numbers where the reader needs
them, and which keys must be there. A manifest that does not fit is one FormatError line naming
the place, e.g. ``character.chains[0].target_joints[1]: expected a string, got 7``.

Array members are named by strings here; their dtypes and shapes are checked when they are read
(``project._read_npy``), and the relations between fields (parents inside the skeleton, a chain's
track inside the library) by the constructors that build the character.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from animesh.engine.errors import FormatError

_INT_RANGE = 1 << 31  # whole numbers are stored in int16…int64 columns: keep them in int32


@dataclass(frozen=True)
class Opt:
    """A key that may be missing (or null, with ``null=True``)."""
    spec: object
    null: bool = True


@dataclass(frozen=True)
class Null:
    """A value that may be null."""
    spec: object


@dataclass(frozen=True)
class IntIn:
    """A whole number from ``lo`` to ``hi``."""
    lo: int
    hi: int


@dataclass(frozen=True)
class ListOf:
    spec: object
    min_len: int = 0


STR, INT, NUMBER, BOOL, OBJECT, ANY = "string", "whole number", "finite number", "true or false", "object", "any"
MEMBER = STR  # the zip member holding an array

NAMES = ListOf(STR)
JOINT_OR_NONE = IntIn(-1, (1 << 15) - 1)  # parents are int16: -1 for a root
CHARACTER = {
    "name": STR,
    "skeleton": {"names": NAMES, "parent": ListOf(JOINT_OR_NONE), "offset": MEMBER, "rest_rotation": MEMBER},
    "modeling": MEMBER,
    "bindings": MEMBER,
    "chains": ListOf({"chain_id": INT, "track": INT, "target_joints": ListOf(STR, 2), "time_offset": NUMBER,
                      "layer": INT, "source_joints": Opt(NAMES), "params": MEMBER, "basis": MEMBER,
                      "frames": MEMBER}),
    "tracks": ListOf({"name": STR, "source_joints": NAMES, "times": MEMBER, "params": MEMBER, "basis": MEMBER,
                      "rotations": MEMBER}),
    "default_binds": Opt(ListOf(ListOf(NAMES, 2)), null=False),
    "meta": Opt({"warnings": Opt(ListOf(STR), null=False)}),
    "skin": Opt({"name": Opt(STR, null=False), "rest_vertices": MEMBER, "rest_normals": MEMBER, "triangles": MEMBER,
                 "joints": MEMBER, "weights": MEMBER, "inverse_bind": MEMBER, "colors": Opt(MEMBER)}),
    "takes": Opt(ListOf({"name": STR, "tracks": ListOf(INT), "part": STR, "start": NUMBER, "duration": NUMBER,
                         "layer": Opt(INT, null=False), "muted": Opt(BOOL, null=False),
                         "root": Opt(MEMBER, null=False)}), null=False),
}
MANIFEST = {
    "format": STR,
    "format_version": INT,
    "character": CHARACTER,
    "edit_log": Opt({"ops": Opt(ListOf(OBJECT), null=False), "cursor": Opt(INT, null=False)}),
    "base": Opt(CHARACTER),
}


def _kind(v) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if len(repr(v)) <= 24 else f"a {len(repr(v))}-digit number"
    if isinstance(v, str):
        return repr(v) if len(v) <= 24 else "a long string"
    return "a list" if isinstance(v, list) else "an object"


def check(value, spec, where: str) -> None:
    """Raise ValueError("where: what") where ``value`` does not fit ``spec``."""
    if isinstance(spec, Null):
        if value is not None:
            check(value, spec.spec, where)
        return
    if isinstance(spec, Opt):  # an Opt outside a dict: the value is present
        if value is not None or not spec.null:
            check(value, spec.spec, where)
        return
    if isinstance(spec, dict):
        if not isinstance(value, dict):
            raise ValueError(f"{where}: expected an object, got {_kind(value)}")
        for key, sub in spec.items():
            at = f"{where}.{key}" if where else key
            if key not in value:
                if isinstance(sub, Opt):
                    continue
                raise ValueError(f"{at}: missing")
            if isinstance(sub, Opt) and value[key] is None:
                if sub.null:
                    continue
                raise ValueError(f"{at}: expected {_what(sub.spec)}, got null")
            check(value[key], sub.spec if isinstance(sub, Opt) else sub, at)
        return
    if isinstance(spec, IntIn):
        if not (isinstance(value, int) and not isinstance(value, bool) and spec.lo <= value <= spec.hi):
            raise ValueError(f"{where}: expected a whole number from {spec.lo} to {spec.hi}, got {_kind(value)}")
        return
    if isinstance(spec, ListOf):
        if not isinstance(value, list):
            raise ValueError(f"{where}: expected a list, got {_kind(value)}")
        if len(value) < spec.min_len:
            raise ValueError(f"{where}: expected at least {spec.min_len} items, got {len(value)}")
        for i, item in enumerate(value):
            check(item, spec.spec, f"{where}[{i}]")
        return
    ok = {
        STR: lambda v: isinstance(v, str),
        INT: lambda v: isinstance(v, int) and not isinstance(v, bool) and -_INT_RANGE <= v < _INT_RANGE,
        NUMBER: lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v),
        BOOL: lambda v: isinstance(v, bool),
        OBJECT: lambda v: isinstance(v, dict),
        ANY: lambda v: True,
    }[spec](value)
    if not ok:
        raise ValueError(f"{where}: expected a {spec}, got {_kind(value)}")


def _what(spec) -> str:
    if isinstance(spec, dict):
        return "an object"
    if isinstance(spec, ListOf):
        return "a list"
    return f"a {spec}"


def check_character(character, path: str, where: str) -> None:
    """FormatError where a packed character (one inside an edit-log operation) does not fit
    :data:`CHARACTER`."""
    try:
        check(character, CHARACTER, where)
    except ValueError as e:
        raise FormatError(f"{path}: manifest.json: {e}") from None


def check_manifest(manifest, path: str) -> None:
    """FormatError naming ``path`` and the place where ``manifest`` does not fit :data:`MANIFEST`."""
    try:
        check(manifest, MANIFEST, "")
    except ValueError as e:
        raise FormatError(f"{path}: manifest.json: {e}") from None
