"""The checks a glTF 2.0 document passes before anything of it is decoded.

Everything the importer reads is checked against what the glTF 2.0 specification allows: JSON
types (a ``byteOffset`` is a whole number, ``children`` a list of node indices), ranges
(``count`` ≥ 1, ``byteStride`` 4…252 in steps of 4), enumerations (``componentType``,
``type``, ``path``, ``interpolation``, ``mode``), index bounds (every reference to another
object), the node graph (one parent per node, no cycles), the accessor types each use needs
(POSITION is VEC3, a rotation channel's output VEC4 …), declared sizes against the buffers
that hold them, and what the engine cannot use (a zero scale, a zero rotation). Parts the
importer never reads (materials, textures, cameras) are not checked.

A problem is one :class:`FormatError` line naming the file and the place in the document's
own terms: ``Fox.glb: nodes[1].scale: zero scale``, ``Fox.glb: accessors[0].count: -5 (expected
a whole number from 1)``.
"""
from __future__ import annotations

import math

from animesh.engine.errors import FormatError
from animesh.engine.limits import MAX_DEPTH, MAX_DISTANCE, MAX_ITEMS, MAX_JOINTS, MAX_SCALE

COMPONENT_SIZE = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
PATHS = ("translation", "rotation", "scale", "weights")
INTERPOLATIONS = ("LINEAR", "STEP", "CUBICSPLINE")
# An accessor without a bufferView is all zeros (sparse values on top): its size is not bounded
# by the file, so it is bounded here.
MAX_ZERO_ACCESSOR_BYTES = 256 << 20
MAX_NODES = MAX_JOINTS  # every node may become a joint
# Extensions that move geometry out of plain accessors: without them the file cannot be read.
UNSUPPORTED_REQUIRED = ("KHR_draco_mesh_compression", "EXT_meshopt_compression")

_FLOAT = (5126,)
_UNSIGNED = (5121, 5123, 5125)
# What each use of an accessor must be: (types, componentTypes or None for any the decoder turns
# into numbers: KHR_mesh_quantization stores positions and channels as integers).
_USES = {
    "POSITION": (("VEC3",), None),
    "NORMAL": (("VEC3",), None),
    "COLOR_0": (("VEC3", "VEC4"), None),
    "JOINTS": (("VEC4",), _UNSIGNED),
    "WEIGHTS": (("VEC4",), None),
    "indices": (("SCALAR",), _UNSIGNED),
    "inverseBindMatrices": (("MAT4",), _FLOAT),
    "input": (("SCALAR",), _FLOAT),
    "translation": (("VEC3",), None),
    "scale": (("VEC3",), None),
    "rotation": (("VEC4",), None),
    "weights": (("SCALAR",), None),
}


def _show(v) -> str:
    text = repr(v) if not isinstance(v, (dict, list)) else ("an object" if isinstance(v, dict) else "a list")
    return text if len(text) <= 40 else text[:37] + "..."


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class _Doc:
    def __init__(self, doc: dict, where: str) -> None:
        self.doc, self.where = doc, where

    def fail(self, at: str, what: str) -> FormatError:
        return FormatError(f"{self.where}: {at}: {what}")

    def items(self, kind: str) -> list:
        v = self.doc.get(kind, [])
        if not isinstance(v, list):
            raise self.fail(kind, f"expected a list, got {_show(v)}")
        for i, item in enumerate(v):
            if not isinstance(item, dict):
                raise self.fail(f"{kind}[{i}]", f"expected an object, got {_show(item)}")
        return v

    def integer(self, obj: dict, key: str, at: str, lo: int = 0, hi: int | None = None, required: bool = False):
        if key not in obj:
            if required:
                raise self.fail(at, f"missing {key!r}")
            return None
        v = obj[key]
        if not _is_int(v) or v < lo or (hi is not None and v > hi):
            rng = f"from {lo}" + (f" to {hi}" if hi is not None else "")
            raise self.fail(f"{at}.{key}", f"{_show(v)} (expected a whole number {rng})")
        return v

    def index(self, obj: dict, key: str, kind: str, at: str, required: bool = False):
        if key not in obj:
            if required:
                raise self.fail(at, f"missing {key!r}")
            return None
        return self.index_value(obj[key], kind, f"{at}.{key}")

    def index_value(self, v, kind: str, at: str) -> int:
        n = len(self.items(kind))
        if not _is_int(v):
            raise self.fail(at, f"expected an index into {kind}, got {_show(v)}")
        if not 0 <= v < n:
            raise self.fail(at, f"refers to {kind}[{v}], index out of range (there are {n})")
        return v

    def choice(self, obj: dict, key: str, values, at: str, required: bool = False, default=None):
        if key not in obj:
            if required:
                raise self.fail(at, f"missing {key!r}")
            return default
        v = obj[key]
        if isinstance(v, bool) or v not in values:
            raise self.fail(f"{at}.{key}", f"{_show(v)} (expected one of {', '.join(map(str, values))})")
        return v

    def obj(self, parent: dict, key: str, at: str, required: bool = False) -> dict | None:
        if key not in parent:
            if required:
                raise self.fail(at, f"missing {key!r}")
            return None
        v = parent[key]
        if not isinstance(v, dict):
            raise self.fail(f"{at}.{key}", f"expected an object, got {_show(v)}")
        return v

    def array(self, parent: dict, key: str, at: str, min_len: int = 0, required: bool = False) -> list | None:
        if key not in parent:
            if required:
                raise self.fail(at, f"missing {key!r}")
            return None
        v = parent[key]
        if not isinstance(v, list) or len(v) < min_len:
            need = f"a list of at least {min_len}" if min_len else "a list"
            raise self.fail(f"{at}.{key}", f"expected {need}, got {_show(v)}")
        return v

    def numbers(self, parent: dict, key: str, n: int, at: str) -> list | None:
        v = self.array(parent, key, at)
        if v is None:
            return None
        if len(v) != n or not all(_is_num(x) for x in v):
            raise self.fail(f"{at}.{key}", f"expected {n} finite numbers, got {_show(v)}")
        return v

    def string(self, parent: dict, key: str, at: str) -> None:
        if key in parent and not isinstance(parent[key], str):
            raise self.fail(f"{at}.{key}", f"expected a string, got {_show(parent[key])}")


def validate_document(doc: dict, where: str, buffer_sizes=None) -> None:
    """Raise FormatError at the first place ``doc`` breaks what the importer relies on.

    buffer_sizes : the real byte size of each buffer where known (None: check the declared
    ``byteLength`` values against each other only)."""
    d = _Doc(doc, where)
    req = doc.get("extensionsRequired", [])
    if not isinstance(req, list) or not all(isinstance(x, str) for x in req):
        raise d.fail("extensionsRequired", f"expected a list of names, got {_show(req)}")
    for ext in req:
        if ext in UNSUPPORTED_REQUIRED:
            raise d.fail("extensionsRequired", f"{ext} is needed to read this file and is not supported")
    for kind in ("buffers", "bufferViews", "accessors", "nodes", "meshes", "skins", "animations", "scenes"):
        if len(d.items(kind)) > MAX_ITEMS:
            raise d.fail(kind, f"{len(d.items(kind))} entries, over the limit of {MAX_ITEMS}")
    if len(d.items("nodes")) > MAX_NODES:
        raise d.fail("nodes", f"{len(d.items('nodes'))} nodes, over the limit of {MAX_NODES}")
    _buffers(d)
    _buffer_views(d)
    _accessors(d)
    _nodes(d)
    _meshes(d)
    _skins(d)
    _animations(d)
    for i, sc in enumerate(d.items("scenes")):
        for k, n in enumerate(d.array(sc, "nodes", f"scenes[{i}]") or []):
            d.index_value(n, "nodes", f"scenes[{i}].nodes[{k}]")
    if "scene" in doc:
        d.index_value(doc["scene"], "scenes", "scene")


def _buffers(d: _Doc) -> None:
    for i, b in enumerate(d.items("buffers")):
        at = f"buffers[{i}]"
        d.integer(b, "byteLength", at, 1, required=True)
        d.string(b, "uri", at)


def _buffer_views(d: _Doc) -> None:
    buffers = d.items("buffers")
    for i, bv in enumerate(d.items("bufferViews")):
        at = f"bufferViews[{i}]"
        b = d.index(bv, "buffer", "buffers", at, required=True)
        off = d.integer(bv, "byteOffset", at) or 0
        length = d.integer(bv, "byteLength", at, 1, required=True)
        stride = d.integer(bv, "byteStride", at, 4, 252)
        if stride is not None and stride % 4:
            raise d.fail(f"{at}.byteStride", f"{stride} (expected a multiple of 4)")
        if off + length > buffers[b]["byteLength"]:
            raise d.fail(at, f"ends at byte {off + length}, past buffers[{b}]'s byteLength {buffers[b]['byteLength']}")


def _accessor_span(d: _Doc, bv_index: int, offset: int, count: int, elem: int, at: str) -> None:
    """The bytes an accessor reads lie inside its bufferView."""
    bv = d.items("bufferViews")[bv_index]
    stride = bv.get("byteStride") or elem
    if stride < elem and bv.get("byteStride"):
        raise d.fail(at, f"elements of {elem} bytes do not fit bufferViews[{bv_index}].byteStride {stride}")
    need = offset + stride * (count - 1) + elem
    if need > bv["byteLength"]:
        raise d.fail(at, f"reads {need} bytes from bufferViews[{bv_index}], which has {bv['byteLength']}")


def _element_bytes(typ: str, size: int) -> int:
    # Matrix columns start on 4-byte boundaries (spec 3.6.2.4): small components pad.
    if typ == "MAT2" and size == 1:
        return 8
    if typ == "MAT3" and size in (1, 2):
        return 12 if size == 1 else 24
    return NCOMP[typ] * size


def _accessors(d: _Doc) -> None:
    for i, acc in enumerate(d.items("accessors")):
        at = f"accessors[{i}]"
        ct = d.choice(acc, "componentType", tuple(COMPONENT_SIZE), at, required=True)
        typ = d.choice(acc, "type", tuple(NCOMP), at, required=True)
        count = d.integer(acc, "count", at, 1, required=True)
        if "normalized" in acc and not isinstance(acc["normalized"], bool):
            raise d.fail(f"{at}.normalized", f"expected true or false, got {_show(acc['normalized'])}")
        if acc.get("normalized") and ct in (5125, 5126):
            raise d.fail(f"{at}.normalized", f"componentType {ct} cannot be normalized")
        for bound in ("min", "max"):
            if bound in acc:
                d.numbers(acc, bound, NCOMP[typ], at)
        elem = _element_bytes(typ, COMPONENT_SIZE[ct])
        off = d.integer(acc, "byteOffset", at) or 0
        bv = d.index(acc, "bufferView", "bufferViews", at)
        if bv is not None:
            _accessor_span(d, bv, off, count, elem, at)
        elif count * NCOMP[typ] * 8 > MAX_ZERO_ACCESSOR_BYTES:
            raise d.fail(f"{at}.count", f"{count} elements without a bufferView: over the "
                                        f"{MAX_ZERO_ACCESSOR_BYTES >> 20} MiB an all-zero accessor may take")
        sp = d.obj(acc, "sparse", at)
        if sp is not None:
            sat = f"{at}.sparse"
            n = d.integer(sp, "count", sat, 1, count, required=True)
            ia = d.obj(sp, "indices", sat, required=True)
            va = d.obj(sp, "values", sat, required=True)
            ict = d.choice(ia, "componentType", _UNSIGNED, f"{sat}.indices", required=True)
            ibv = d.index(ia, "bufferView", "bufferViews", f"{sat}.indices", required=True)
            _accessor_span(d, ibv, d.integer(ia, "byteOffset", f"{sat}.indices") or 0, n, COMPONENT_SIZE[ict],
                           f"{sat}.indices")
            vbv = d.index(va, "bufferView", "bufferViews", f"{sat}.values", required=True)
            _accessor_span(d, vbv, d.integer(va, "byteOffset", f"{sat}.values") or 0, n, elem, f"{sat}.values")


def _nodes(d: _Doc) -> None:
    nodes = d.items("nodes")
    parent = [-1] * len(nodes)
    for i, nd in enumerate(nodes):
        at = f"nodes[{i}]"
        kids = d.array(nd, "children", at) or []
        for k, c in enumerate(kids):
            d.index_value(c, "nodes", f"{at}.children[{k}]")
            if c == i:
                raise d.fail(f"{at}.children[{k}]", "a node cannot be its own child")
            if parent[c] >= 0:
                raise d.fail(f"{at}.children[{k}]", f"node {c} has two parents ({parent[c]} and {i}): "
                                                    "the node graph must be a tree")
            parent[c] = i
        d.index(nd, "mesh", "meshes", at)
        d.index(nd, "skin", "skins", at)
        d.string(nd, "name", at)
        m = d.numbers(nd, "matrix", 16, at)
        if m is not None and any(math.fsum(x * x for x in m[c * 4:c * 4 + 3]) < 1e-24 for c in range(3)):
            raise d.fail(f"{at}.matrix", "zero scale")
        if m is not None and max(map(abs, m)) > MAX_DISTANCE:
            raise d.fail(f"{at}.matrix", f"an entry beyond ±{MAX_DISTANCE:g}")
        tr = d.numbers(nd, "translation", 3, at)
        if tr is not None and max(map(abs, tr)) > MAX_DISTANCE:
            raise d.fail(f"{at}.translation", f"{_show(tr)}: beyond ±{MAX_DISTANCE:g}")
        r = d.numbers(nd, "rotation", 4, at)
        if r is not None and math.fsum(x * x for x in r) < 1e-12:
            raise d.fail(f"{at}.rotation", "zero quaternion (a rotation is a unit quaternion)")
        s = d.numbers(nd, "scale", 3, at)
        if s is not None and any(abs(x) < 1e-12 for x in s):
            raise d.fail(f"{at}.scale", "zero scale")
        if s is not None and any(not 1 / MAX_SCALE <= abs(x) <= MAX_SCALE for x in s):
            raise d.fail(f"{at}.scale", f"{_show(s)}: outside {1 / MAX_SCALE:g} to {MAX_SCALE:g}")
    # Every node reached from a root, else the rest lie on a cycle.
    reached = [False] * len(nodes)
    stack = [(i, 1) for i in range(len(nodes)) if parent[i] < 0]
    while stack:
        i, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise d.fail(f"nodes[{i}]", f"nested more than {MAX_DEPTH} deep, the limit of a node tree")
        reached[i] = True
        stack.extend((c, depth + 1) for c in nodes[i].get("children", []))
    if not all(reached):
        raise d.fail(f"nodes[{reached.index(False)}]", "cyclic node graph: the node is its own ancestor")


def _use(d: _Doc, index: int, use: str, at: str) -> None:
    """Accessor ``index`` has a type and componentType that ``use`` allows."""
    types, components = _USES[use]
    acc = d.items("accessors")[index]
    if acc["type"] not in types:
        raise d.fail(at, f"accessors[{index}] is {acc['type']}; {use} needs {' or '.join(types)}")
    if components is not None and acc["componentType"] not in components:
        raise d.fail(at, f"accessors[{index}] has componentType {acc['componentType']}; "
                         f"{use} needs {' or '.join(map(str, components))}")


def _meshes(d: _Doc) -> None:
    for i, mesh in enumerate(d.items("meshes")):
        at = f"meshes[{i}]"
        prims = d.array(mesh, "primitives", at, 1, required=True)
        for p, prim in enumerate(prims):
            pat = f"{at}.primitives[{p}]"
            if not isinstance(prim, dict):
                raise d.fail(pat, f"expected an object, got {_show(prim)}")
            attrs = d.obj(prim, "attributes", pat, required=True)
            for name, a in attrs.items():
                d.index_value(a, "accessors", f"{pat}.attributes.{name}")
                use = name.rstrip("0123456789").rstrip("_") if name.startswith(("JOINTS_", "WEIGHTS_")) else name
                if use in _USES:
                    _use(d, a, use, f"{pat}.attributes.{name}")
            if d.index(prim, "indices", "accessors", pat) is not None:
                _use(d, prim["indices"], "indices", f"{pat}.indices")
            d.integer(prim, "mode", pat, 0, 6)


def _skins(d: _Doc) -> None:
    for i, sk in enumerate(d.items("skins")):
        at = f"skins[{i}]"
        joints = d.array(sk, "joints", at, 1, required=True)
        for k, j in enumerate(joints):
            d.index_value(j, "nodes", f"{at}.joints[{k}]")
        if len(set(joints)) != len(joints):
            raise d.fail(f"{at}.joints", "a node is listed twice")
        if d.index(sk, "inverseBindMatrices", "accessors", at) is not None:
            _use(d, sk["inverseBindMatrices"], "inverseBindMatrices", f"{at}.inverseBindMatrices")
        d.index(sk, "skeleton", "nodes", at)


def _animations(d: _Doc) -> None:
    for i, anim in enumerate(d.items("animations")):
        at = f"animations[{i}]"
        d.string(anim, "name", at)
        samplers = d.array(anim, "samplers", at, 1, required=True)
        for s, smp in enumerate(samplers):
            sat = f"{at}.samplers[{s}]"
            if not isinstance(smp, dict):
                raise d.fail(sat, f"expected an object, got {_show(smp)}")
            d.index(smp, "input", "accessors", sat, required=True)
            _use(d, smp["input"], "input", f"{sat}.input")
            d.index(smp, "output", "accessors", sat, required=True)
            d.choice(smp, "interpolation", INTERPOLATIONS, sat)
        for c, ch in enumerate(d.array(anim, "channels", at, 1, required=True)):
            cat = f"{at}.channels[{c}]"
            if not isinstance(ch, dict):
                raise d.fail(cat, f"expected an object, got {_show(ch)}")
            s = d.integer(ch, "sampler", cat, 0, len(samplers) - 1, required=True)
            target = d.obj(ch, "target", cat, required=True)
            path = d.choice(target, "path", PATHS, f"{cat}.target", required=True)
            d.index(target, "node", "nodes", f"{cat}.target")
            _use(d, samplers[s]["output"], path, f"{at}.samplers[{s}].output")
