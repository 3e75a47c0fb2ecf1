"""The edit log and the registry of operations: :data:`OPS` maps each ``"op"`` name to its
class (skeleton and skin operations from :mod:`systems.editing.skeleton_ops`, motion and layer
operations from :mod:`systems.editing.motion_ops`, takes from :mod:`systems.editing.take_ops`,
added shapes from :mod:`systems.editing.shape_ops`, sketched parts from :mod:`systems.editing.part_ops`,
names, take splits and trims and the loop points from :mod:`systems.editing.name_ops`);
:func:`op_from_json` builds one from its JSON
object; :class:`EditLog` walks a list of operations with undo and redo."""
from __future__ import annotations

from animesh.components.character import Character
from animesh.engine.errors import UserError
from animesh.engine.limits import MAX_EDITS, MAX_EDITS_PER_RUN, MAX_JOINTS, MAX_UNDO_BYTES, MAX_VERTICES
from animesh.systems.editing.base import EditError, Op, json_key
from animesh.systems.editing.cut_ops import CutStroke
from animesh.systems.editing.motion_ops import PasteLayer, PasteMotion, RecordLayer, TimeShift
from animesh.systems.editing.name_ops import Rename, RenameTake, SetLoop, SplitTake, TrimTake
from animesh.systems.editing.part_ops import MirrorPart, Sketch, TransformPart
from animesh.systems.editing.shape_ops import AddShape
from animesh.systems.editing.skeleton_ops import CopyPart, Cut, DeletePart, InsertNode, Merge, PoseBone, RemoveNode
from animesh.systems.editing.take_ops import AddTake, RemoveTake, SetTake

OPS = {cls.name: cls for cls in (PoseBone, InsertNode, RemoveNode, Cut, Merge, CopyPart, PasteMotion,
                                 PasteLayer, RecordLayer, TimeShift, DeletePart, AddTake, SetTake, RemoveTake, AddShape,
                                 Sketch, MirrorPart, TransformPart, CutStroke, Rename, RenameTake, SplitTake,
                                 TrimTake, SetLoop)}
# Fields an op may leave out (an op class adds its own in ``optional``).
OPTIONAL = {"name_", "layer"}


def op_from_json(d) -> Op:
    """An operation from its JSON object ``{"op": name, ...}``; unknown ops or fields and
    missing fields raise EditError."""
    if not isinstance(d, dict) or not isinstance(d.get("op"), str):
        raise EditError("an operation is a JSON object with an \"op\" field naming it")
    cls = OPS.get(d["op"])
    if cls is None:
        raise EditError(f"unknown operation {d['op']!r} (known: {', '.join(sorted(OPS))}, undo, redo)")
    by_json = {json_key(k): k for k in cls.keys}
    extra = sorted(set(d) - set(by_json) - {"op"})
    if extra:
        raise EditError(f"{d['op']}: unknown field {extra[0]!r} (fields: {', '.join(by_json)})")
    optional = OPTIONAL | set(getattr(cls, "optional", ()))
    missing = [j for j, k in by_json.items() if k not in optional and j not in d]
    if missing:
        raise EditError(f"{d['op']}: missing field {missing[0]!r}")
    return cls(**{by_json[j]: v for j, v in d.items() if j != "op"})


def _check_size(ch: Character) -> None:
    """An edit whose result is past the ceilings (copies of copies) is refused before it is kept."""
    if ch.skeleton.joint_count > MAX_JOINTS:
        raise EditError(f"the result would have {ch.skeleton.joint_count} joints, over the limit of {MAX_JOINTS}")
    n = 0 if ch.skin is None else len(ch.skin.rest_vertices)
    if n > MAX_VERTICES:
        raise EditError(f"the result would have {n} vertices, over the limit of {MAX_VERTICES}")


def _array_bytes(ch: Character, seen: set[int]) -> int:
    """Bytes of the arrays of ``ch`` not yet in ``seen`` (ids of buffers counted already)."""
    arrays = [ch.skeleton.offset, ch.modeling]
    if ch.skin is not None:
        s = ch.skin
        arrays += [s.rest_vertices, s.rest_normals, s.triangles, s.joints, s.weights]
    for tr in ch.tracks:
        arrays += [tr.times, tr.rotations]
    n = 0
    for a in arrays:
        owner = a if a.base is None else a.base
        if id(owner) not in seen:
            seen.add(id(owner))
            n += a.nbytes
    return n


class EditLog:
    """A base Character, the operations applied to it (JSON-serialisable), and a cursor.

    ``current`` is the Character after ``ops[:cursor]``. Undo steps the cursor back (exactly, by
    the inverse kept when the op ran, or by replaying from ``base`` for ops loaded from a
    file); redo re-applies; a new op drops the redo tail."""

    def __init__(self, base: Character, ops=None, cursor=None, current: Character | None = None):
        self.base = base
        self.ops = list(ops or [])
        self.cursor = len(self.ops) if cursor is None else int(cursor)
        self.current = current if current is not None else self._replay(self.cursor)

    def _replay(self, n):
        ch = self.base
        for i, op in enumerate(self.ops[:n]):
            try:
                ch = op.apply(ch)
            except UserError as e:
                raise EditError(f"edit log op {i} ({op.name}): {e}") from None
        return ch

    def apply(self, op) -> Character:
        if isinstance(op, dict):
            op = op_from_json(op)
        if self.cursor >= MAX_EDITS:
            raise EditError(f"the edit log holds {MAX_EDITS} operations, its limit (save, and edit the saved project)")
        after = op.apply(self.current)
        _check_size(after)
        self.current = after
        del self.ops[self.cursor:]
        self.ops.append(op)
        self.cursor += 1
        self._bound_history()
        return self.current

    def _bound_history(self) -> None:
        """Keep the Characters undo steps back to within MAX_UNDO_BYTES of arrays (shared arrays
        counted once); older steps forget theirs and are undone by replaying from ``base``."""
        seen: set[int] = set()
        total = _array_bytes(self.current, seen) + _array_bytes(self.base, seen)
        for op in reversed(self.ops[:self.cursor]):
            if op.before is None:
                continue
            total += _array_bytes(op.before, seen)
            if total > MAX_UNDO_BYTES:
                op.before = None

    def undo(self) -> Character:
        if self.cursor == 0:
            raise EditError("nothing to undo")
        op = self.ops[self.cursor - 1]
        before = op.before
        self.cursor -= 1
        self.current = before if before is not None else self._replay(self.cursor)
        return self.current

    def redo(self) -> Character:
        if self.cursor >= len(self.ops):
            raise EditError("nothing to redo")
        self.current = self.ops[self.cursor].apply(self.current)
        self.cursor += 1
        return self.current

    def run(self, items) -> Character:
        """Apply a JSON list of ops (dicts with ``"op"``; ``undo``/``redo`` walk the log). On the
        first bad op raise EditError("op N (name): reason") and leave the log as it was."""
        saved = (list(self.ops), self.cursor, self.current)
        if not isinstance(items, list):
            raise EditError("the ops file must hold a JSON list of operations")
        if len(items) > MAX_EDITS_PER_RUN:
            raise EditError(f"{len(items)} operations, over the limit of {MAX_EDITS_PER_RUN} in one run")
        for i, item in enumerate(items):
            name = item.get("op", "?") if isinstance(item, dict) else "?"
            try:
                if not isinstance(item, dict):
                    raise EditError("an operation is a JSON object with \"op\"")
                if name == "undo":
                    self.undo()
                elif name == "redo":
                    self.redo()
                else:
                    self.apply(op_from_json(item))
            except UserError as e:
                self.ops, self.cursor, self.current = saved
                raise EditError(f"op {i} ({name}): {e}") from None
        return self.current

    def to_json(self) -> dict:
        return {"ops": [op.to_json() for op in self.ops], "cursor": self.cursor}

    @classmethod
    def from_json(cls, base: Character, data, current: Character | None = None) -> "EditLog":
        ops = [op_from_json(o) for o in data.get("ops", [])]
        cursor = int(data.get("cursor", len(ops)))
        if not 0 <= cursor <= len(ops):
            raise EditError(f"edit log cursor {cursor} outside 0..{len(ops)}")
        return cls(base, ops, cursor, current)
