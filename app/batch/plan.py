"""What a batch will run: motions × targets as pairs, their output paths and input hashes.

A pair is a plain dict (strings, numbers, lists), the one argument of the worker's task, so the
same pairs run on a local or a remote cluster:

    key          "<target>/<motion>"            the pair's name in the report and golden file
    motion       the stream spec (absolute path, FILE.glb#Anim, or a built-in name)
    motion_name  the motion's name: its path under the folder or glob it came from, no suffix
    target       the target spec (absolute path or a built-in scene name)
    target_name  the target's name: the scene name or the file's stem
    out_dir      absolute output folder
    formats      ["npz", "glb", "bvh"] in the order given
    binds        ["SRC=TGT", ...] from the bind file, or None for the target's default bindings
    match        K (bind the K-th match candidate of the first frame), or None
    dt, fps      tick length (s) of the replay; key rate of glb/bvh outputs
    input_sha256 hash of everything the pair's result depends on (see :func:`input_hash`)

Outputs go to ``out_dir/<target_name>/<motion_name>.<ext>``; the pair's state (its report row,
written by the client after its outputs) to ``out_dir/.animesh-batch/<target_name>/<motion_name>.json``. A
resumed batch skips a pair whose state has the same input hash and whose outputs all exist.
"""
from __future__ import annotations

import fnmatch
import glob
import hashlib
import importlib.util
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

from animesh.engine.errors import FormatError, UserError
from animesh.engine.fileio import read_json
from animesh.scenes.gltf_import import inspect_gltf
from animesh.scenes.loaders import BUILTIN_STREAMS, SCENES, builtin_walk_path, parse_bind

FORMATS = ("npz", "glb", "bvh")
FOLDER_SUFFIXES = (".bvh", ".mcap", ".glb", ".gltf")  # what a folder scan picks up
GLOB_SUFFIXES = FOLDER_SUFFIXES + (".json",)  # a glob may also name Leap playback recordings
STATE_DIR = ".animesh-batch"
# The packages whose code decides a pair's result; their sources are part of every input hash.
CODE_PACKAGES = ("animesh.components", "animesh.engine", "animesh.systems", "animesh.devices",
                 "animesh.scenes", "animesh.app")


@dataclass(frozen=True)
class Named:
    """A motion or a target: ``spec`` as the loaders take it, ``name`` for paths and the report,
    ``path`` the file whose bytes are hashed (None for a built-in)."""

    spec: str
    name: str
    path: str | None


# ------------------------------------------------------------------ motions and targets

def _safe(name: str) -> str:
    """A name usable as one path component."""
    name = re.sub(r"[\\/\x00-\x1f]", "_", name).strip()
    return "_" + name if name.startswith(".") or not name else name


def _gltf_animations(path: Path) -> list[str]:
    """The animation names of a glTF file; [] when it has none or cannot be read (the task then
    reports the file's problem as its row)."""
    try:
        return [a["name"] for a in inspect_gltf(path)["animations"]]
    except Exception:  # noqa: BLE001 (a broken file is the task's failed row, not a stopped plan)
        return []


def _file_motions(path: Path, name: str) -> list[Named]:
    if path.suffix.lower() in (".glb", ".gltf"):
        anims = _gltf_animations(path)
        if len(anims) > 1:
            return [Named(f"{path}#{a}", f"{name}.{_safe(a)}", str(path)) for a in anims]
    return [Named(str(path), name, str(path))]


def _glob_base(pattern: str) -> Path:
    """The folder a glob's matches are named relative to: its leading parts without wildcards."""
    parts = Path(pattern).parts
    fixed = []
    for p in parts:
        if glob.has_magic(p):
            break
        fixed.append(p)
    return Path(*fixed) if fixed else Path(".")


def expand_motions(items: list[str], exclude: str | None = None) -> list[Named]:
    """``--motions`` values (each a folder, a glob, a file, ``FILE.glb#Anim`` or a built-in
    stream name) → motions with unique names, in a stable order. Files under ``exclude`` (the
    output folder, when it lies inside the library) are not motions."""
    found: list[Named] = []
    for item in items:
        if item in BUILTIN_STREAMS:
            found.append(Named(item, item, str(builtin_walk_path())))
            continue
        path, _, anim = item.partition("#") if "#" in item and not os.path.exists(item) else (item, "", "")
        p = Path(path)
        if anim:
            if not p.is_file():
                raise UserError(f"--motions {item}: {path}: no such file")
            found.append(Named(f"{p.resolve()}#{anim}", f"{p.stem}.{_safe(anim)}", str(p.resolve())))
        elif p.is_dir():
            files = sorted(f for f in p.rglob("*") if f.is_file() and f.suffix.lower() in FOLDER_SUFFIXES
                           and STATE_DIR not in f.parts)
            for f in files:
                found.extend(_file_motions(f.resolve(), _safe_rel(f.relative_to(p).with_suffix(""))))
        elif p.is_file():
            found.extend(_file_motions(p.resolve(), _safe(p.stem)))
        elif glob.has_magic(item):
            base = _glob_base(item)
            files = sorted(Path(f) for f in glob.glob(item, recursive=True)
                           if os.path.isfile(f) and Path(f).suffix.lower() in GLOB_SUFFIXES)
            for f in files:
                rel = f.relative_to(base) if f.is_relative_to(base) else Path(f.name)
                found.extend(_file_motions(f.resolve(), _safe_rel(rel.with_suffix(""))))
        else:
            raise UserError(f"--motions {item}: no such file or folder")
    skip = Path(exclude).resolve() if exclude else None
    seen, unique = set(), []
    for m in found:
        if skip is not None and m.path is not None and Path(m.path).is_relative_to(skip):
            continue
        if m.spec not in seen:
            seen.add(m.spec)
            unique.append(m)
    if not unique:
        raise UserError(f"--motions {' '.join(items)}: no motion files found "
                        f"({', '.join(FOLDER_SUFFIXES)} in a folder; also .json through a glob)")
    return _disambiguate(unique)


def _safe_rel(rel: Path) -> str:
    return "/".join(_safe(p) for p in rel.parts)


def _disambiguate(items: list[Named]) -> list[Named]:
    """Names shared by several files (walk.bvh and walk.mcap) get their file suffix back."""
    count: dict[str, int] = {}
    for m in items:
        count[m.name] = count.get(m.name, 0) + 1
    out, taken = [], set()
    for m in items:
        name = m.name
        if count[name] > 1 and m.path is not None:
            name = f"{name}{Path(m.path).suffix.lower()}"
        base, n = name, 2
        while name in taken:
            name = f"{base}_{n}"
            n += 1
        taken.add(name)
        out.append(Named(m.spec, name, m.path))
    return out


def parse_targets(text: str) -> list[Named]:
    """``--targets T1,T2`` (built-in scene names or character files) → targets. A target that
    does not exist is a bad argument (nothing runs); one that exists but cannot be read fails
    its pairs, each with the reason."""
    out = []
    for spec in (s.strip() for s in text.split(",")):
        if not spec:
            continue
        if spec in SCENES:
            out.append(Named(spec, spec, None))
            continue
        p = Path(spec)
        if not p.is_file():
            raise UserError(f"--targets {spec}: no such file or built-in scene ({', '.join(SCENES)})")
        out.append(Named(str(p.resolve()), _safe(p.stem), str(p.resolve())))
    if not out:
        raise UserError("--targets: name at least one target (a scene name or a character file)")
    return _disambiguate(out)


# ------------------------------------------------------------------ the bind file

def load_bind_map(path: str, targets: list[Named]) -> dict[str, list[tuple[str, list[str]]]]:
    """``--bind-file map.json`` → {target name: [(motion name pattern, ["SRC=TGT", ...]), ...]}.

    The file maps a target (its name, the spec given to --targets, or ``"*"`` for any) to either
    a list of ``"SRC=TGT"`` bindings for every motion, or an object from motion-name patterns
    (``fnmatch``: ``"cmu/*"``, ``"*"``) to such lists; the first pattern that matches a motion
    wins. A pair with no entry uses the target's default bindings."""
    doc = read_json(path, 'expected {"TARGET": ["SRC=TGT", ...]} or {"TARGET": {"MOTION_PATTERN": [...]}}')
    if not isinstance(doc, dict):
        raise FormatError(f"{path}: expected a JSON object from target names to bindings")
    by_key: dict[str, list[tuple[str, list[str]]]] = {}
    for key, value in doc.items():
        rules = value.items() if isinstance(value, dict) else [("*", value)]
        parsed = []
        for pattern, binds in rules:
            if not isinstance(binds, list) or not all(isinstance(b, str) for b in binds) or not binds:
                raise FormatError(f"{path}: {key}: {pattern}: expected a list of \"SRC=TGT\" strings")
            for b in binds:
                try:
                    parse_bind(b)
                except UserError as e:
                    raise FormatError(f"{path}: {key}: {e}") from None
            parsed.append((str(pattern), list(binds)))
        by_key[str(key)] = parsed
    known = {t.name for t in targets} | {t.spec for t in targets} | {"*"}
    known |= {Path(t.spec).name for t in targets}
    unknown = sorted(set(by_key) - known)
    if unknown:
        raise FormatError(f"{path}: {', '.join(unknown)}: not among --targets ({', '.join(t.name for t in targets)})")
    out = {}
    for t in targets:
        for key in (t.name, t.spec, Path(t.spec).name, "*"):
            if key in by_key:
                out[t.name] = by_key[key]
                break
    return out


def binds_for(bind_map, target: Named, motion: Named) -> list[str] | None:
    for pattern, binds in bind_map.get(target.name, []):
        if fnmatch.fnmatchcase(motion.name, pattern):
            return binds
    return None


# ------------------------------------------------------------------ hashes

_FILE_HASHES: dict[tuple[str, int, int], str] = {}


def file_sha256(path: str) -> str:
    """sha256 of a file's bytes (and, for a .gltf, of the buffers it names), cached by
    (path, mtime, size); a file that cannot be read hashes as its error so its task reports it."""
    try:
        st = os.stat(path)
    except OSError as e:
        return f"unreadable: {e.strerror}"
    key = (path, st.st_mtime_ns, st.st_size)
    if key not in _FILE_HASHES:
        h = hashlib.sha256()
        for p in [path] + _gltf_buffers(path):
            try:
                with open(p, "rb") as fh:
                    for block in iter(lambda: fh.read(1 << 20), b""):
                        h.update(block)
            except OSError as e:
                h.update(f"unreadable: {e.strerror}".encode())
        _FILE_HASHES[key] = h.hexdigest()
    return _FILE_HASHES[key]


def _gltf_buffers(path: str) -> list[str]:
    if not path.lower().endswith(".gltf"):
        return []
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
        uris = [b.get("uri", "") for b in doc.get("buffers", []) + doc.get("images", [])]
    except (OSError, ValueError, AttributeError, TypeError):
        return []
    folder = os.path.dirname(path)
    return [os.path.join(folder, u) for u in uris if isinstance(u, str) and u and not u.startswith("data:")]


_CODE: list[str] = []


def code_fingerprint() -> str:
    """sha256 of the sources (and built-in data) of the packages that compute a pair: a result
    made by other code is not the same result, so a resumed batch recomputes it."""
    if not _CODE:
        h = hashlib.sha256()
        for pkg in CODE_PACKAGES:
            spec = importlib.util.find_spec(pkg)
            for root in (spec.submodule_search_locations or []) if spec else []:
                for f in sorted(Path(root).rglob("*")):
                    if f.is_file() and (f.suffix == ".py" or f.parent.name == "data") and "__pycache__" not in f.parts:
                        h.update(str(f.relative_to(root)).encode() + b"\0")
                        h.update(f.read_bytes())
        _CODE.append(h.hexdigest())
    return _CODE[0]


def input_hash(motion: Named, target: Named, binds, match, dt: float, fps: float) -> str:
    """What a pair's outputs depend on: the motion's and the target's bytes (a built-in's name),
    the bindings asked for, the tick length and key rate, and the code."""
    doc = {"motion": motion.spec if motion.path is None else [Path(motion.spec).name, file_sha256(motion.path)],
           "target": target.spec if target.path is None else file_sha256(target.path),
           "binds": binds, "match": match, "dt": float(dt), "fps": float(fps), "code": code_fingerprint()}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


# ------------------------------------------------------------------ pairs, outputs, resume

def parse_formats(text: str) -> list[str]:
    formats = []
    for f in (s.strip().lower().lstrip(".") for s in text.split(",")):
        if f and f not in formats:
            if f not in FORMATS:
                raise UserError(f"--format {text}: {f!r} is not one of {', '.join(FORMATS)}")
            formats.append(f)
    if not formats:
        raise UserError(f"--format {text!r}: name at least one of {', '.join(FORMATS)}")
    return formats


def plan_pairs(motions: list[Named], targets: list[Named], out_dir: str, formats: list[str],
               bind_map=None, match: int | None = None, dt: float = 1.0 / 120.0, fps: float = 30.0) -> list[dict]:
    """Every (motion, target) pair as the plain dict the task takes, targets outermost."""
    out_dir = str(Path(out_dir).resolve())
    pairs = []
    for t in targets:
        for m in motions:
            binds = binds_for(bind_map or {}, t, m)
            pairs.append({"key": f"{t.name}/{m.name}", "motion": m.spec, "motion_name": m.name,
                          "target": t.spec, "target_name": t.name, "out_dir": out_dir,
                          "formats": list(formats), "binds": binds, "match": match, "dt": float(dt),
                          "fps": float(fps),
                          "input_sha256": input_hash(m, t, binds, match, dt, fps)})
    return pairs


def output_path(pair: dict, fmt: str) -> Path:
    return Path(pair["out_dir"]) / pair["target_name"] / f"{pair['motion_name']}.{fmt}"


def state_path(pair: dict) -> Path:
    return Path(pair["out_dir"]) / STATE_DIR / pair["target_name"] / f"{pair['motion_name']}.json"


def completed_state(pair: dict) -> dict | None:
    """The stored state of a pair done earlier with the same inputs and every output asked for
    now present, or None when the pair must run."""
    path = state_path(pair)
    try:
        with open(path, encoding="utf-8") as fh:
            state = json.load(fh)
    except (OSError, ValueError):
        return None
    row = state.get("row") if isinstance(state, dict) else None
    if not isinstance(row, dict) or row.get("input_sha256") != pair["input_sha256"] or row.get("status") != "ok":
        return None
    if not all(output_path(pair, f).is_file() for f in pair["formats"]):
        return None
    return state
