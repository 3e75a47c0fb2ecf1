"""What the studio calls each edit: a short label per edit-log op ("merge tentacle1_6 onto
mantle", "record take 2 on arm2_0"), the undo history the History panel lists, and counts
with their nouns ("1 take", "2 takes")."""
from __future__ import annotations


def plural(n: int, noun: str) -> str:
    """``n`` and ``noun``, plural unless n is 1 ("1 take", "0 takes", "3 joints")."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _seconds(v) -> str:
    try:
        return f"{float(v):+.2f} s"
    except (TypeError, ValueError):
        return str(v)


def op_label(op: dict) -> str:
    """A short label for one edit-log op (its JSON object, as ``Op.to_json`` gives it)."""
    kind = op.get("op", "?")
    g = op.get
    labels = {
        "merge": lambda: f"merge {g('part')} onto {g('onto')}",
        "cut": lambda: f"cut {g('bone')} at {float(g('at', 0.5)):.2f}",
        "copy": lambda: f"copy {g('part')}" + (f" as {g('as')}{g('part')}" if g("as") else ""),
        "delete": lambda: f"delete {g('part')}",
        "mirror": lambda: f"mirror {g('part')}",
        "transform": lambda: f"move {g('part')}",
        "time_shift": lambda: f"shift {g('part')} {_seconds(g('seconds'))}",
        "add_take": lambda: f"record {g('name')} on {g('part')}",
        "remove_take": lambda: f"delete {g('take')}",
        "set_take": lambda: f"{'mute' if g('muted') else 'unmute'} {g('take')}",
        "insert_node": lambda: f"insert a node on {g('bone')}",
        "remove_node": lambda: f"remove node {g('node')}",
        "pose": lambda: f"pose {g('bone')}",
        "sketch": lambda: f"sketch {g('name', 'a part')}",
        "add_shape": lambda: f"add {g('source')}" + (f" onto {g('part')}" if g("part") else ""),
        "paste_motion": lambda: f"paste motion onto {(g('to') or ['?'])[0]}",
        "rename": lambda: f"rename {g('from')} to {g('to')}",
        "rename_take": lambda: f"rename {g('take')} to {g('to')}",
        "split_take": lambda: f"split {g('take')} at {float(g('at')):.2f} s",
        "trim_take": lambda: f"trim {g('take')}" + "".join(
            f" {w} {float(g(k)):.2f} s" for k, w in (("start", "from"), ("end", "to")) if g(k) is not None),
        "set_loop": lambda: ("loop " + " ".join(f"{k} {float(g(k)):.2f} s" for k in ("in", "out") if g(k) is not None)
                             if g("in") is not None or g("out") is not None else "loop over every take"),
    }
    make = labels.get(kind)
    if make is None:
        return kind.replace("_", " ")
    try:
        return make()
    except (TypeError, ValueError, IndexError):
        return kind.replace("_", " ")


def history(log) -> list[tuple[str, bool]]:
    """The edit log as the History panel lists it: (label, done) per op, oldest first; the
    ops after the cursor are undone (redo brings them back)."""
    if log is None:
        return []
    return [(op_label(op.to_json()), i < log.cursor) for i, op in enumerate(log.ops)]
