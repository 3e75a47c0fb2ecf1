"""The ``.animesh`` project file: a zip of ``manifest.json`` and ``.npy`` arrays.

manifest.json holds the format version, the character (skeleton names and parents, chain
bindings, tracks' names, skin name), the edit log (``{"ops": [...], "cursor": n}``) and, for
every array, the zip member that stores it. Arrays (offsets, rest and modeling rotations,
binding rows, chain params/basis/frames, track times/params/basis/rotations, skin vertices,
normals, triangles, joints, weights, inverse binds, colors) are ``.npy`` files, read with
``allow_pickle=False``. When the log holds operations the state before the first one is stored
too (members under ``base/``) so undo works across sessions.

Saving is atomic (``engine.fileio.atomic_write``: a temporary file in the same folder, fsync,
``os.replace``; temporary files of killed saves are removed at the next save) and
deterministic: members sorted, fixed timestamps, so save → load → save gives the same bytes.
"""
from __future__ import annotations

import io
import json
import os
import re
import tokenize
import zipfile
import zlib

import numpy as np

from animesh.components.binding import BINDING_DTYPE, ChainBinding
from animesh.components.character import Character
from animesh.components.motion import MotionTrack, Take
from animesh.components.skeleton import Skeleton
from animesh.components.skin import Skin
from animesh.engine.errors import FormatError, UserError
from animesh.engine.fileio import atomic_write
from animesh.engine.limits import MAX_JOINTS, MAX_POSES, MAX_VERTICES
from animesh.scenes.project_manifest import check_character, check_manifest
from animesh.systems.editing.log import EditLog

FORMAT = "animesh-project"
FORMAT_VERSION = 2  # 2: takes, and arrays or characters inside edit-log operations
# Limits on what a project zip may declare, checked before anything is inflated (README, bad input).
MAX_MEMBER_BYTES = 1 << 30        # one member, inflated
MAX_PROJECT_BYTES = 4 << 30       # all members together, inflated
MAX_MANIFEST_BYTES = 64 << 20     # manifest.json, inflated
MAX_RATIO = 100                   # inflated : compressed, for members over _RATIO_FREE_BYTES
_RATIO_FREE_BYTES = 16 << 20
_MEMBER_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*(/[A-Za-z0-9_][A-Za-z0-9_.\-]*)*$")
_DATE = (1980, 1, 1, 0, 0, 0)


def _json_safe(meta: dict) -> dict:
    out = {}
    for k, v in sorted(meta.items()):
        if str(k).startswith("_"):
            continue
        try:
            json.dumps(v)
        except (TypeError, ValueError):
            continue
        out[str(k)] = v
    return out


class _Members:
    """The .npy members of a project being saved. An array met twice — the same memory seen
    the same way, as when the base and the current character share every array an edit did not
    touch — is stored once, and read back as one array (so save → load → save is identical)."""

    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}
        self._seen: dict[tuple, tuple[str, np.ndarray]] = {}

    def add(self, key: str, a) -> str:
        a = np.asarray(a)
        ident = (a.__array_interface__["data"][0], a.shape, a.strides, a.dtype.str) if a.size else None
        if ident is not None and ident in self._seen:
            return self._seen[ident][0]
        self.arrays[key] = np.ascontiguousarray(a)
        if ident is not None:
            self._seen[ident] = (key, a)  # holding ``a`` keeps its memory (and address) alive
        return key


def _pack_character(ch: Character, prefix: str, arrays: _Members) -> dict:
    def arr(name, a):
        return arrays.add(f"{prefix}{name}.npy", a)

    sk = ch.skeleton
    m = {
        "name": ch.name,
        "skeleton": {"names": list(sk.names), "parent": [int(p) for p in sk.parent],
                     "offset": arr("skeleton/offset", sk.offset), "rest_rotation": arr("skeleton/rest_rotation", sk.rest_rotation)},
        "modeling": arr("modeling", ch.modeling),
        "bindings": arr("bindings", ch.bindings),
        "chains": [],
        "tracks": [],
        "default_binds": [[list(a), list(b)] for a, b in ch.default_binds],
        "meta": _json_safe(ch.meta),
        "skin": None,
        "takes": [{"name": t.name, "tracks": [int(k) for k in t.tracks], "part": t.part, "start": float(t.start),
                   "duration": float(t.duration), "layer": int(t.layer), "muted": bool(t.muted)} for t in ch.takes],
    }
    for i, t in enumerate(ch.takes):
        if t.root is not None:  # the root travel the take recorded
            m["takes"][i]["root"] = arr(f"takes/{i}/root", t.root)
    for i, c in enumerate(ch.chains):
        m["chains"].append({"chain_id": int(c.chain_id), "track": int(c.track), "target_joints": list(c.target_joints),
                            "time_offset": float(c.time_offset), "layer": int(c.layer),
                            "source_joints": None if c.source_joints is None else list(c.source_joints),
                            "params": arr(f"chains/{i}/params", c.params), "basis": arr(f"chains/{i}/basis", c.basis),
                            "frames": arr(f"chains/{i}/frames", c.frames)})
    for i, t in enumerate(ch.tracks):
        m["tracks"].append({"name": t.name, "source_joints": list(t.source_joints),
                            "times": arr(f"tracks/{i}/times", t.times), "params": arr(f"tracks/{i}/params", t.params),
                            "basis": arr(f"tracks/{i}/basis", t.basis), "rotations": arr(f"tracks/{i}/rotations", t.rotations)})
    if ch.skin is not None:
        s = ch.skin
        m["skin"] = {"name": s.name, **{k: arr(f"skin/{k}", getattr(s, k)) for k in
                                         ("rest_vertices", "rest_normals", "triangles", "joints", "weights", "inverse_bind")}}
        if s.colors is not None:
            m["skin"]["colors"] = arr("skin/colors", s.colors)
    return m


def _lift(value, prefix: str, arrays: _Members):
    """An edit-log value made JSON: arrays become ``{"npy": member}``, characters
    ``{"character": packed}`` (their arrays members under ``prefix``)."""
    if isinstance(value, np.ndarray):
        return {"npy": arrays.add(f"{prefix}.npy", value)}
    if isinstance(value, Character):
        return {"character": _pack_character(value, prefix + "/", arrays)}
    if isinstance(value, dict):
        return {k: _lift(v, f"{prefix}/{k}", arrays) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_lift(v, f"{prefix}/{i}", arrays) for i, v in enumerate(value)]
    return value


def _sink(value, r: "_Reader", where: str):
    """The inverse of :func:`_lift`: members read back as arrays and characters."""
    if isinstance(value, dict):
        if set(value) == {"npy"}:
            return r.array(value["npy"], where)
        if set(value) == {"character"}:
            check_character(value["character"], r.path, where)
            return _unpack_character(r, value["character"], where)
        return {k: _sink(v, r, where) for k, v in value.items()}
    if isinstance(value, list):
        return [_sink(v, r, where) for v in value]
    return value


def save_project(path, character: Character, log=None) -> None:
    """Write ``character`` (the current state) and the edit log ``log`` (a
    :class:`systems.editing.log.EditLog` or None) to ``path`` atomically."""
    arrays = _Members()
    manifest = {"format": FORMAT, "format_version": FORMAT_VERSION,
                "character": _pack_character(character, "", arrays),
                "edit_log": _lift(log.to_json(), "log", arrays) if log is not None else {"ops": [], "cursor": 0},
                "base": None}
    if log is not None and log.ops:
        manifest["base"] = _pack_character(log.base, "base/", arrays)
    members = {"manifest.json": json.dumps(manifest, sort_keys=True, indent=1).encode()}
    for k, a in arrays.arrays.items():
        buf = io.BytesIO()
        np.save(buf, a, allow_pickle=False)
        members[k] = buf.getvalue()

    def write(f) -> None:
        with zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as z:
            for name in sorted(members):
                info = zipfile.ZipInfo(name, date_time=_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                z.writestr(info, members[name], compresslevel=6)

    atomic_write(path, write, durable=True)


class _Reader:
    """The members of a project zip, checked before anything is inflated: safe names, each
    name once, stored or deflated, declared sizes within the limits and the file, a compression
    ratio a real array can have; arrays are read through their .npy header, whose declared
    shape must account for the member's size exactly."""

    def __init__(self, path, z: zipfile.ZipFile):
        self.path, self.z = path, z
        self.names: set[str] = set()
        self._loaded: dict[str, np.ndarray] = {}
        file_size = os.path.getsize(path)
        total = 0
        for info in z.infolist():
            n = info.filename
            if not _MEMBER_RE.match(n) or ".." in n.split("/"):
                raise FormatError(f"{path}: unsafe member name {n!r} in the project zip")
            if n in self.names:
                raise FormatError(f"{path}: member {n!r} appears twice in the project zip")
            if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                raise FormatError(f"{path}: {n}: compression method {info.compress_type} (a project is "
                                  "stored or deflated)")
            if info.flag_bits & 0x1:
                raise FormatError(f"{path}: {n}: encrypted member")
            if info.header_offset + info.compress_size > file_size:
                raise FormatError(f"{path}: {n}: declares {info.compress_size} compressed bytes at byte "
                                  f"{info.header_offset}, past the end of the {file_size}-byte file")
            if info.file_size > MAX_MEMBER_BYTES:
                raise FormatError(f"{path}: member {n!r} is too large ({info.file_size} bytes, "
                                  f"the limit is {MAX_MEMBER_BYTES})")
            stored = info.compress_type == zipfile.ZIP_STORED
            if (stored and info.file_size != info.compress_size) or (
                    info.file_size > _RATIO_FREE_BYTES and info.file_size > MAX_RATIO * info.compress_size):
                raise FormatError(f"{path}: {n}: declares {info.file_size} bytes from {info.compress_size} "
                                  f"compressed (more than {MAX_RATIO}:1 for a member over {_RATIO_FREE_BYTES} bytes)")
            total += info.file_size
            self.names.add(n)
        if total > MAX_PROJECT_BYTES:
            raise FormatError(f"{path}: members add up to {total} bytes, the limit is {MAX_PROJECT_BYTES}")

    def _fail(self, key, e) -> FormatError:
        return FormatError(f"{self.path}: {key}: damaged zip member ({type(e).__name__}: {e})".splitlines()[0])

    def member(self, key: str, limit: int = MAX_MEMBER_BYTES) -> bytes:
        """The inflated bytes of member ``key`` (at most ``limit``)."""
        if self.z.getinfo(key).file_size > limit:
            raise FormatError(f"{self.path}: {key}: {self.z.getinfo(key).file_size} bytes, the limit is {limit}")
        try:
            return self.z.read(key)
        except (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError) as e:
            raise self._fail(key, e) from None

    def array(self, key, where, dtype=None, shape=None):
        if not isinstance(key, str) or key not in self.names or not key.endswith(".npy"):
            raise FormatError(f"{self.path}: {where}: missing array member {key!r}")
        a = self._loaded.get(key)
        if a is None:
            try:
                with self.z.open(key) as fh:
                    a = _read_npy(fh, self.z.getinfo(key).file_size, dtype, shape)
            except _NpyError as e:
                raise FormatError(f"{self.path}: {key}: {e}") from None
            except (zipfile.BadZipFile, zlib.error, OSError, EOFError) as e:
                raise self._fail(key, e) from None
            # One member read by several owners (base and current) is one array again, as saved.
            self._loaded[key] = a
        if dtype is not None and a.dtype != np.dtype(dtype):
            raise FormatError(f"{self.path}: {key}: dtype {a.dtype}, expected {np.dtype(dtype)}")
        if shape is not None and (a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape))):
            raise FormatError(f"{self.path}: {key}: shape {a.shape}, expected {shape}")
        return a


class _NpyError(ValueError):
    pass


def _read_npy(fh, size: int, dtype=None, shape=None) -> np.ndarray:
    """An array from a .npy stream of ``size`` bytes: the header is read and checked first
    (version, no Python objects, the expected ``dtype`` and ``shape`` (None: any length), and
    data bytes = shape × itemsize = what is left), then exactly the data is read."""
    try:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            got_shape, fortran, got_dtype = np.lib.format.read_array_header_1_0(fh)
        elif version == (2, 0):
            got_shape, fortran, got_dtype = np.lib.format.read_array_header_2_0(fh)
        else:
            raise _NpyError(f".npy format version {version[0]}.{version[1]} (1.0 or 2.0 expected)")
    except _NpyError:
        raise
    except (ValueError, SyntaxError, TypeError, tokenize.TokenError) as e:  # a damaged header
        why = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise _NpyError(f"not a readable .npy array ({why})") from None
    if got_dtype.hasobject:
        raise _NpyError("holds Python objects (a project holds plain arrays only)")
    if dtype is not None and got_dtype != np.dtype(dtype):
        raise _NpyError(f"dtype {got_dtype}, expected {np.dtype(dtype)}")
    if shape is not None and (len(got_shape) != len(shape)
                              or any(s is not None and s != d for s, d in zip(shape, got_shape))):
        raise _NpyError(f"shape {got_shape}, expected {shape}")
    count = 1
    for d in got_shape:
        count *= int(d)
    nbytes = count * got_dtype.itemsize
    if nbytes != size - fh.tell():
        raise _NpyError(f"header declares shape {got_shape} of {got_dtype} ({nbytes} bytes), "
                        f"the member holds {size - fh.tell()} after the header")
    flat = np.empty(count, dtype=got_dtype)
    view = memoryview(flat.view(np.uint8))
    filled = 0
    while filled < nbytes:
        n = fh.readinto(view[filled:])
        if not n:
            raise _NpyError(f"ends after {filled} of {nbytes} data bytes")
        filled += n
    fh.read(1)  # at the end: the zip's CRC check runs
    return flat.reshape(got_shape, order="F" if fortran else "C")


def _check_values(ch: Character, path, where: str) -> None:
    """FormatError where a loaded array holds what no saved character can: a value that is not
    finite, a zero quaternion, a singular inverse bind matrix, times or chain parameters that do
    not rise. (Shapes, dtypes and index bounds were checked as the arrays were read.)"""
    def fail(what):
        raise FormatError(f"{path}: {where}: {what}")

    sk = ch.skeleton
    if sk.joint_count > MAX_JOINTS:
        fail(f"{sk.joint_count} joints, over the limit of {MAX_JOINTS}")
    if ch.skin is not None and len(ch.skin.rest_vertices) > MAX_VERTICES:
        fail(f"{len(ch.skin.rest_vertices)} vertices, over the limit of {MAX_VERTICES}")
    # Tracks may share one member: what replay samples grows with each track that names it.
    samples = sum(t.rotations.size // 4 for t in ch.tracks)
    if samples > MAX_POSES:
        fail(f"its {len(ch.tracks)} tracks hold {samples} rotations, over the limit of {MAX_POSES}")
    quats = [("skeleton rest_rotation", sk.rest_rotation), ("modeling", ch.modeling)]
    plain = [("skeleton offset", sk.offset)]
    for i, c in enumerate(ch.chains):
        quats.append((f"chains[{i}] frames", c.frames))
        plain += [(f"chains[{i}] params", c.params), (f"chains[{i}] basis", c.basis)]
        if not np.isfinite(c.time_offset):
            fail(f"chains[{i}] time_offset is not finite")
    for i, t in enumerate(ch.tracks):
        quats.append((f"tracks[{i}] rotations", t.rotations))
        plain += [(f"tracks[{i}] times", t.times), (f"tracks[{i}] params", t.params), (f"tracks[{i}] basis", t.basis)]
    plain += [(f"takes[{i}] root", t.root) for i, t in enumerate(ch.takes) if t.root is not None]
    if ch.skin is not None:
        s = ch.skin
        plain += [("skin " + k, getattr(s, k)) for k in ("rest_vertices", "rest_normals", "weights", "inverse_bind")]
        if s.colors is not None:
            plain.append(("skin colors", s.colors))
    for what, a in plain + quats:
        a = np.asarray(a)
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            fail(f"{what} holds a value that is not finite")
    for what, q in quats:
        if q.size and not np.all(np.sum(np.asarray(q, np.float64) ** 2, axis=-1) > 1e-12):
            fail(f"{what} holds a zero quaternion")
    for i, t in enumerate(ch.tracks):
        if np.any(np.diff(t.times) <= 0) or np.any(np.diff(t.params) < 0):
            fail(f"tracks[{i}]: times must rise and chain parameters must not fall")
    for i, t in enumerate(ch.takes):
        if t.root is not None and np.any(np.diff(t.root[:, 0]) < 0):
            fail(f"takes[{i}]: root travel times must not fall")
    for i, c in enumerate(ch.chains):
        if np.any(np.diff(c.params) < 0):
            fail(f"chains[{i}]: chain parameters must not fall")
    if ch.skin is not None and len(ch.skin.inverse_bind):
        det = np.linalg.det(ch.skin.inverse_bind[:, :3, :3])
        if not np.all(np.abs(det) > 1e-30):
            fail(f"skin inverse_bind[{int(np.argmax(~(np.abs(det) > 1e-30)))}] is a singular matrix")


def _unpack_character(r: _Reader, m: dict, where: str) -> Character:
    try:
        s = m["skeleton"]
        j = len(s["names"])
        sk = Skeleton(s["names"], s["parent"], r.array(s["offset"], where, np.float64, (j, 3)),
                      r.array(s["rest_rotation"], where, np.float64, (j, 4)))
        tracks = [MotionTrack(r.array(t["times"], where, np.float64, (None,)), r.array(t["params"], where, np.float64, (None,)),
                              r.array(t["basis"], where, np.float64, (3, 3)), r.array(t["rotations"], where, np.float64, (None, None, 4)),
                              source_joints=list(t["source_joints"]), name=str(t["name"])) for t in m["tracks"]]
        chains = []
        for c in m["chains"]:
            k1 = len(c["target_joints"])
            chains.append(ChainBinding(chain_id=int(c["chain_id"]), track=int(c["track"]), target_joints=list(c["target_joints"]),
                                       params=r.array(c["params"], where, np.float64, (k1,)),
                                       basis=r.array(c["basis"], where, np.float64, (3, 3)),
                                       frames=r.array(c["frames"], where, np.float64, (k1 - 1, 4)),
                                       time_offset=float(c["time_offset"]), layer=int(c["layer"]),
                                       source_joints=c.get("source_joints")))
            if not 0 <= chains[-1].track < len(tracks):
                raise ValueError(f"chain {c['chain_id']} names track {c['track']}, the library has {len(tracks)}")
            sk.chain(chains[-1].target_joints)
        bindings = r.array(m["bindings"], where, BINDING_DTYPE, (None,))
        if len(bindings) and (bindings["joint"].max() >= j or bindings["joint"].min() < 0
                              or bindings["track"].max() >= len(tracks) or bindings["track"].min() < 0):
            raise ValueError("binding rows point outside the skeleton or the motion library")
        skin = None
        if m.get("skin"):
            k = m["skin"]
            skin = Skin(*(r.array(k[n], where) for n in ("rest_vertices", "rest_normals", "triangles", "joints", "weights")),
                        inverse_bind=r.array(k["inverse_bind"], where, np.float64, (j, 4, 4)),
                        colors=r.array(k["colors"], where) if k.get("colors") else None, name=str(k.get("name", "")))
            if skin.vertex_count and int(skin.joints.max()) >= j:
                raise ValueError("skin joint index outside the skeleton")
        takes = [Take(str(t["name"]), [int(k) for k in t["tracks"]], str(t["part"]), float(t["start"]),
                      float(t["duration"]), int(t.get("layer", 0)), bool(t.get("muted", False)),
                      root=r.array(t["root"], where, np.float64, (None, 4)) if t.get("root") else None)
                 for t in m.get("takes", [])]
        for t in takes:
            if any(not 0 <= k < len(tracks) for k in t.tracks):
                raise ValueError(f"take {t.name!r} names a track outside the library of {len(tracks)}")
        ch = Character(name=str(m["name"]), skeleton=sk, skin=skin,
                       modeling=r.array(m["modeling"], where, np.float64, (j, 4)), bindings=bindings, chains=chains,
                       tracks=tracks, default_binds=[(list(a), list(b)) for a, b in m.get("default_binds", [])],
                       meta=dict(m.get("meta") or {}), takes=takes)
        _check_values(ch, r.path, where)
        return ch
    except FormatError:
        raise
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise FormatError(f"{r.path}: {where}: {type(e).__name__}: {e}") from None


def open_project(path):
    """Read a project: returns (character, EditLog). Raises FormatError on a damaged file or a
    newer format version."""

    path = os.fspath(path)
    try:
        z = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile, ValueError, EOFError, NotImplementedError) as e:
        raise FormatError(f"{path}: not an animesh project (a zip file): {e}".splitlines()[0]) from None
    with z:
        r = _Reader(path, z)
        if "manifest.json" not in r.names:
            raise FormatError(f"{path}: no manifest.json: not an animesh project")
        try:
            m = json.loads(r.member("manifest.json", MAX_MANIFEST_BYTES))
        except (ValueError, UnicodeDecodeError) as e:
            raise FormatError(f"{path}: manifest.json is not valid JSON: {e}") from None
        except RecursionError:
            raise FormatError(f"{path}: manifest.json is nested too deeply") from None
        if not isinstance(m, dict) or m.get("format") != FORMAT:
            raise FormatError(f"{path}: manifest.json is not an animesh project manifest")
        v = m.get("format_version")
        if not isinstance(v, int) or v < 1:
            raise FormatError(f"{path}: bad format_version {v!r}")
        if v > FORMAT_VERSION:
            raise FormatError(f"{path}: project format version {v} is newer than this animesh reads "
                              f"(up to {FORMAT_VERSION}): update animesh to open it")
        check_manifest(m, path)
        current = _unpack_character(r, m.get("character") or {}, "character")
        base = _unpack_character(r, m["base"], "base") if m.get("base") else current
        log_json = m.get("edit_log") or {}
        try:
            log_json = _sink(log_json, r, "edit_log")
        except (KeyError, TypeError, ValueError, IndexError) as e:
            raise FormatError(f"{path}: edit_log: {type(e).__name__}: {e}") from None
    try:
        log = EditLog.from_json(base, log_json, current=current)
    except UserError as e:
        raise FormatError(f"{path}: edit_log: {e}") from None
    return current, log


def load_project(path) -> Character:
    """The project's current Character (what ``load_target`` gives for ``.animesh``)."""
    return open_project(path)[0]


def inspect_project(path) -> dict:
    """A JSON-able summary of a project (for ``animesh inspect``)."""
    ch, log = open_project(path)
    dur = ch.motion_end()  # what export and replay of the project cover
    return {"file": os.fspath(path), "kind": "animesh project", "format_version": FORMAT_VERSION,
            "character": ch.name, "joints": ch.skeleton.joint_count, "shapes": [s[0] for s in ch.shapes()],
            "chains": [",".join(c.target_joints) for c in ch.chains], "tracks": len(ch.tracks),
            "seconds": round(float(dur), 6), "vertices": ch.skin.vertex_count if ch.skin is not None else 0,
            "edit_log": [o.to_json() for o in log.ops], "edit_cursor": log.cursor}
