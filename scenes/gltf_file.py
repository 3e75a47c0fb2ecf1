"""The glTF 2.0 container (``.gltf`` with external or embedded buffers, ``.glb``) and its
accessors, decoded with numpy (strides, sparse, normalized integers), and mesh primitives read
into arrays. Every problem in a file becomes one :class:`FormatError` line naming the place."""
from __future__ import annotations

import base64
import json
import struct
import urllib.parse
from pathlib import Path

import numpy as np

from animesh.engine.errors import FormatError
from animesh.scenes.gltf_validate import validate_document

COMPONENT = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}


NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


_UNORM = {np.uint8: 255.0, np.uint16: 65535.0, np.uint32: 4294967295.0}


_SNORM = {np.int8: 127.0, np.int16: 32767.0}

# Whether a buffer's uri may name a file outside the glTF's own folder ("../../etc/hostname").
# Off: batch and the kiosk read files people upload, and such a uri would read (and, through
# the size in a message, reveal) any file the process can. One policy for the process, set by
# the command line's --allow-outside.
_OUTSIDE = {"allowed": False}


def allow_buffers_outside(flag: bool) -> None:
    """Let (``True``) or stop glTF buffer uris naming files outside the glTF's folder."""
    _OUTSIDE["allowed"] = bool(flag)


class GltfFile:
    """A parsed glTF document and its buffers; ``accessor(i)`` decodes one accessor."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.where = self.path.name
        self.doc, glb_bin = _read_container(self.path)
        validate_document(self.doc, self.where)
        self.buffers = self._load_buffers(glb_bin)
        self._cache: dict[int, np.ndarray] = {}

    def fail(self, what: str) -> FormatError:
        return FormatError(f"{self.where}: {what}")

    def items(self, kind: str) -> list:
        v = self.doc.get(kind, [])
        if not isinstance(v, list):
            raise self.fail(f"'{kind}' must be a list")
        return v

    def ref(self, kind: str, i, where: str) -> dict:
        """``doc[kind][i]`` with a one-line error when ``i`` is not a valid index."""
        lst = self.items(kind)
        if not isinstance(i, int) or isinstance(i, bool) or not 0 <= i < len(lst):
            raise self.fail(f"{where} refers to {kind}[{i}], index out of range (there are {len(lst)})")
        return lst[i]

    def _load_buffers(self, glb_bin: bytes | None) -> list[bytes]:
        """Each buffer's first ``byteLength`` bytes (validated: a whole number ≥ 1): the GLB
        binary chunk, a data URI, or a regular file next to the glTF, whose real size must
        cover what the buffer declares."""
        out = []
        for i, b in enumerate(self.items("buffers")):
            n = b["byteLength"]
            uri = b.get("uri")
            if uri is None:
                if i != 0 or glb_bin is None:
                    raise self.fail(f"buffers[{i}] has no uri and there is no GLB binary chunk")
                data = glb_bin
            elif uri.startswith("data:"):
                try:
                    data = base64.b64decode(uri.split(",", 1)[1], validate=False)
                except (IndexError, ValueError) as e:
                    raise self.fail(f"buffers[{i}].uri: bad data URI ({e})") from None
            else:
                data = self._external(i, uri, n)
            if len(data) < n:
                raise self.fail(f"buffers[{i}] has {len(data)} bytes, byteLength says {n} (truncated?)")
            out.append(data[:n] if len(data) > n else data)
        return out

    def _external(self, i: int, uri: str, n: int) -> bytes:
        name = urllib.parse.unquote(uri)
        if urllib.parse.urlsplit(uri).scheme or Path(name).is_absolute():
            raise self.fail(f"buffers[{i}].uri: {uri!r}: only relative file names and data: URIs are read")
        f = self.path.parent / name
        try:
            folder = self.path.parent.resolve()
            if not _OUTSIDE["allowed"] and folder not in f.resolve().parents:
                raise self.fail(f"buffers[{i}].uri: {uri[:80]!r} names a file outside the glTF's folder "
                                "(--allow-outside reads it)")
            if not f.is_file():
                raise self.fail(f"buffers[{i}]: external file {uri!r} not found next to the glTF")
            size = f.stat().st_size
            if size < n:
                raise self.fail(f"buffers[{i}]: external file {uri!r} has {size} bytes, "
                                f"byteLength says {n} (truncated?)")
            with open(f, "rb") as fh:
                return fh.read(n)
        except OSError as e:
            raise self.fail(f"buffers[{i}]: cannot read external file {uri!r} ({e.strerror or e})") from None

    def _view(self, bv_index: int, where: str) -> tuple[bytes, int, int, int | None]:
        bv = self.ref("bufferViews", bv_index, where)
        buf = self.buffers[_checked_index(self, "buffers", bv.get("buffer"), f"bufferView {bv_index}")]
        off, length = int(bv.get("byteOffset", 0)), int(bv.get("byteLength", 0))
        if off + length > len(buf):
            raise self.fail(f"bufferView {bv_index} ends at byte {off + length}, past its buffer's {len(buf)} bytes")
        return buf, off, length, bv.get("byteStride")

    def _read(self, bv_index, byte_offset, count, dtype, ncomp, where, elem_bytes=None):
        buf, off, length, stride = self._view(bv_index, where)
        item = np.dtype(dtype).itemsize
        elem = elem_bytes or item * ncomp
        stride = int(stride) if stride else elem
        need = byte_offset + stride * (count - 1) + elem if count else 0
        if need > length:
            raise self.fail(f"{where} reads {need} bytes from bufferView {bv_index}, which has {length}")
        if elem_bytes is not None:  # matrix columns padded to 4 bytes: read raw rows, then pick
            raw = np.ndarray((count, elem), np.uint8, buf, off + byte_offset, (stride, 1)).copy()
            return raw
        a = np.ndarray((count, ncomp), dtype, buf, off + byte_offset, (stride, item))
        return np.array(a)

    def accessor(self, i: int, where: str = "") -> np.ndarray:
        """Decoded accessor ``i`` as (count, ncomp); float64 for float or normalized data, else
        the integer dtype. NaN / infinity and out-of-range sparse indices raise FormatError."""
        if i in self._cache:
            return self._cache[i]
        acc = self.ref("accessors", i, where or "an attribute")
        name = f"accessor {i}" + (f" ({acc['name']})" if acc.get("name") else "")
        try:
            dtype = COMPONENT[acc["componentType"]]
            ncomp = NCOMP[acc["type"]]
            count = int(acc["count"])
        except KeyError as e:
            raise self.fail(f"{name} has a bad or missing {e}") from None
        elem_bytes = _matrix_elem_bytes(acc["type"], np.dtype(dtype).itemsize)
        if "bufferView" in acc:
            a = self._read(acc["bufferView"], int(acc.get("byteOffset", 0)), count, dtype, ncomp, name, elem_bytes)
            if elem_bytes is not None:
                a = _unpad_matrix(a, acc["type"], dtype)
        else:
            a = np.zeros((count, ncomp), dtype)
        sp = acc.get("sparse")
        if sp:
            n = int(sp.get("count", 0))
            ia, va = sp.get("indices", {}), sp.get("values", {})
            idt = COMPONENT.get(ia.get("componentType"))
            if idt is None or idt == np.float32:
                raise self.fail(f"{name}: sparse indices have a bad componentType")
            idx = self._read(ia.get("bufferView"), int(ia.get("byteOffset", 0)), n, idt, 1, f"{name} sparse indices")[:, 0]
            vals = self._read(va.get("bufferView"), int(va.get("byteOffset", 0)), n, dtype, ncomp, f"{name} sparse values")
            if n and int(idx.max()) >= count:
                raise self.fail(f"{name}: sparse index {int(idx.max())} out of range (count {count})")
            a = a.copy()
            a[idx.astype(np.int64)] = vals
        if acc.get("normalized"):
            if dtype in _UNORM:
                a = a.astype(np.float64) / _UNORM[dtype]
            elif dtype in _SNORM:
                a = np.maximum(a.astype(np.float64) / _SNORM[dtype], -1.0)
            else:
                raise self.fail(f"{name}: float data cannot be normalized")
        elif dtype == np.float32:
            with np.errstate(invalid="ignore"):  # a signalling NaN in the file: refused just below
                a = a.astype(np.float64)
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            bad = int(np.argmax(~np.all(np.isfinite(a), axis=1)))
            raise self.fail(f"{name} contains NaN or infinity (element {bad})")
        self._cache[i] = a
        return a


def _checked_index(g: GltfFile, kind: str, i, where: str) -> int:
    g.ref(kind, i, where)
    return int(i)


def _matrix_elem_bytes(typ: str, item: int) -> int | None:
    # Matrix columns start on 4-byte boundaries (spec 3.6.2.4): only small components pad.
    if typ == "MAT2" and item == 1:
        return 8
    if typ == "MAT3" and item in (1, 2):
        return 12 if item == 1 else 24
    return None


def _unpad_matrix(raw: np.ndarray, typ: str, dtype) -> np.ndarray:
    n = 2 if typ == "MAT2" else 3
    item = np.dtype(dtype).itemsize
    col = raw.shape[1] // n
    cols = [raw[:, c * col:c * col + n * item].copy().view(dtype) for c in range(n)]
    return np.concatenate(cols, axis=1)


def _read_container(path: Path) -> tuple[dict, bytes | None]:
    try:
        data = path.read_bytes()
    except OSError as e:
        raise FormatError(f"{path}: cannot read ({e.strerror})") from None
    where = path.name
    if data[:4] == b"glTF":
        if len(data) < 20:
            raise FormatError(f"{where}: truncated GLB ({len(data)} bytes, the header alone is 20)")
        _, version, total = struct.unpack_from("<4sII", data, 0)
        if version != 2:
            raise FormatError(f"{where}: GLB version {version}, only 2 is supported")
        if total > len(data):
            raise FormatError(f"{where}: truncated GLB: header says {total} bytes, file has {len(data)}")
        pos, js, binchunk = 12, None, None
        while pos + 8 <= total:
            n, kind = struct.unpack_from("<II", data, pos)
            if pos + 8 + n > total:
                raise FormatError(f"{where}: truncated GLB: chunk at byte {pos} needs {n} bytes, {total - pos - 8} left")
            chunk = data[pos + 8:pos + 8 + n]
            if kind == 0x4E4F534A and js is None:
                js = chunk
            elif kind == 0x004E4942 and binchunk is None:
                binchunk = chunk
            pos += 8 + n
        if js is None:
            raise FormatError(f"{where}: GLB has no JSON chunk")
    else:
        js, binchunk = data, None
    try:
        doc = json.loads(js.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise FormatError(f"{where}: not valid glTF JSON ({e})") from None
    except RecursionError:
        raise FormatError(f"{where}: not valid glTF JSON (nested too deeply)") from None
    asset = doc.get("asset") if isinstance(doc, dict) else None
    if not isinstance(asset, dict) or not str(asset.get("version", "")).startswith("2"):
        raise FormatError(f"{where}: not a glTF 2.0 file (asset.version missing or not 2.x)")
    return doc, binchunk


def vertex_normals(v: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (V, 3) float64; +Y where a vertex has no area."""
    n = np.zeros_like(v, dtype=np.float64)
    if len(tri):
        fn = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
        for c in range(3):
            np.add.at(n, tri[:, c], fn)
    ln = np.linalg.norm(n, axis=1)
    n[ln < 1e-20] = (0.0, 1.0, 0.0)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def read_mesh(g, mi: int, where: str, warnings: list[str]) -> dict:
    """Mesh ``mi``'s primitives concatenated: positions (V,3), normals (V,3), triangles (T,3),
    colors (V,3) or None, joints / weights lists of (V,4) per set (empty when unskinned)."""
    mesh = g.ref("meshes", mi, where)
    pos, nrm, tris, cols, js, wts, base = [], [], [], [], [], [], 0
    for pi, prim in enumerate(mesh.get("primitives", [])):
        at = prim.get("attributes", {})
        pw = f"mesh {mi} primitive {pi}"
        if "POSITION" not in at:
            raise g.fail(f"{pw} has no POSITION")
        v = g.accessor(at["POSITION"], f"{pw} POSITION")[:, :3].astype(np.float64)
        nv = len(v)
        if "indices" in prim:
            idx = g.accessor(prim["indices"], f"{pw} indices")[:, 0].astype(np.int64)
            if len(idx) and (idx.max() >= nv or idx.min() < 0):
                raise g.fail(f"{pw}: vertex index {int(idx.max())} out of range ({nv} vertices)")
        else:
            idx = np.arange(nv)
        mode = prim.get("mode", 4)
        if mode == 4:
            t = idx[: len(idx) // 3 * 3].reshape(-1, 3)
        elif mode == 5 and len(idx) >= 3:
            k = np.arange(len(idx) - 2)
            t = np.stack([idx[k], idx[k + 1 + (k % 2)], idx[k + 2 - (k % 2)]], axis=1)
        elif mode == 6 and len(idx) >= 3:
            k = np.arange(1, len(idx) - 1)
            t = np.stack([np.full_like(k, idx[0]), idx[k], idx[k + 1]], axis=1)
        else:
            warnings.append(f"{pw}: mode {mode} has no triangles; only its vertices are kept")
            t = np.zeros((0, 3), dtype=np.int64)
        n = g.accessor(at["NORMAL"], f"{pw} NORMAL")[:, :3] if "NORMAL" in at else vertex_normals(v, t)
        c = g.accessor(at["COLOR_0"], f"{pw} COLOR_0")[:, :3].astype(np.float64) if "COLOR_0" in at else None
        sets = []
        while f"JOINTS_{len(sets)}" in at and f"WEIGHTS_{len(sets)}" in at:
            k = len(sets)
            sets.append((g.accessor(at[f"JOINTS_{k}"], f"{pw} JOINTS_{k}"), g.accessor(at[f"WEIGHTS_{k}"], f"{pw} WEIGHTS_{k}")))
        for a, nm in [(x, f"JOINTS/WEIGHTS_{i}") for i, s in enumerate(sets) for x in s] + [(n, "NORMAL")] + ([(c, "COLOR_0")] if c is not None else []):
            if len(a) != nv:
                raise g.fail(f"{pw}: {nm} has {len(a)} elements, POSITION has {nv}")
        pos.append(v)
        nrm.append(n)
        tris.append(t + base)
        cols.append(c)
        js.append(np.concatenate([s[0] for s in sets], axis=1) if sets else None)
        wts.append(np.concatenate([s[1] for s in sets], axis=1).astype(np.float64) if sets else None)
        base += nv
    if not pos:
        raise g.fail(f"mesh {mi} has no primitives")
    if any(x is None for x in js) and not all(x is None for x in js):
        raise g.fail(f"mesh {mi}: some primitives have JOINTS_0/WEIGHTS_0 and others do not")
    width = max((x.shape[1] for x in js if x is not None), default=0)
    pad = lambda a: np.pad(a, ((0, 0), (0, width - a.shape[1])))  # noqa: E731
    colors = None
    if any(c is not None for c in cols):
        colors = np.concatenate([c if c is not None else np.ones((len(p), 3)) for c, p in zip(cols, pos)])
    return {"positions": np.concatenate(pos), "normals": np.concatenate(nrm), "triangles": np.concatenate(tris),
            "colors": colors, "joints": np.concatenate([pad(x) for x in js]) if width else None,
            "weights": np.concatenate([pad(x) for x in wts]) if width else None}
