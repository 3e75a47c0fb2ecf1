"""The batch's report (``report.json``, ``report.csv``) and its golden file.

report.json: {"pairs", "ok", "failed", "skipped", "not_run", "interrupted", "seconds", "workers",
"scheduler", "dashboard", "rows": [row, ...]} with the rows of :func:`animesh.app.batch.task.run_pair`
(status also "skipped": done by an earlier run with the same inputs, or "not-run": the batch was
interrupted first). report.csv: one line per pair with :data:`CSV_COLUMNS`.

A golden file (``--write-golden GOLDEN.json``) is two files: ``GOLDEN.json`` keeps, per pair
key, its status, frames, ticks, poses_sha256, joint names and the target's size; ``GOLDEN.npz``
beside it (compressed) every tick of every joint: ``<id>_positions`` (T, J, 3) float64 and
``<id>_rotations`` (T, J, 4) float64 (x, y, z, w), world space. ``--check`` compares a run with it
tick by tick (:class:`GoldenCheck`).
"""
from __future__ import annotations

import csv
import io
import math
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from animesh.components import quat
from animesh.engine.errors import FormatError, UserError
from animesh.engine.fileio import atomic_write, read_json, write_json

CSV_COLUMNS = ("target", "motion", "status", "error", "frames", "ticks", "duration", "poses_sha256",
               "warnings", "seconds", "cpu_seconds", "setup_seconds", "worker", "motion_file", "target_file", "outputs")
GOLDEN_VERSION = 2


def summary(rows: list[dict]) -> dict:
    counts = {"pairs": len(rows), "ok": 0, "failed": 0, "skipped": 0, "not_run": 0}
    for r in rows:
        counts[{"ok": "ok", "failed": "failed", "skipped": "skipped"}.get(r["status"], "not_run")] += 1
    return counts


def write_report(out_dir, rows: list[dict], meta: dict) -> dict:
    """``out_dir/report.json`` and ``out_dir/report.csv``, atomically; returns the JSON document."""
    doc = {**summary(rows), **meta, "rows": rows}
    write_json(f"{out_dir}/report.json", doc, indent=1)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rows:
        w.writerow(["" if r.get(c) is None else " | ".join(r[c]) if isinstance(r.get(c), list) else r[c]
                    for c in CSV_COLUMNS])
    data = buf.getvalue().encode()
    atomic_write(f"{out_dir}/report.csv", lambda fh: fh.write(data))
    return doc


def golden_arrays_path(path) -> Path:
    """``GOLDEN.npz`` beside ``GOLDEN.json``."""
    return Path(path).with_suffix(".npz")


class GoldenWriter:
    """Writes a golden file as the pairs come: each pair's arrays go straight into a compressed
    npz (a hidden temporary file until :meth:`finish` renames it into place and writes the JSON),
    so the poses of a whole library are never held at once. :meth:`abort` leaves nothing."""

    def __init__(self, path, settings: dict) -> None:
        self.path, self.settings = Path(path), settings
        self.arrays = golden_arrays_path(path)
        self.ids: dict[str, str] = {}
        fd, self.tmp = tempfile.mkstemp(prefix=f".{self.arrays.name}.", suffix=".tmp", dir=self.arrays.parent)
        self.zip = zipfile.ZipFile(os.fdopen(fd, "wb"), "w", compression=zipfile.ZIP_DEFLATED)

    def add(self, pair: dict, row: dict, poses: dict | None) -> None:
        if poses is None or pair["key"] in self.ids:
            return
        pid = f"p{len(self.ids):05d}"
        for name, a in (("positions", poses["world_positions"]), ("rotations", poses["world_rotations"])):
            with self.zip.open(f"{pid}_{name}.npy", "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.ascontiguousarray(a, np.float64), allow_pickle=False)
        self.ids[pair["key"]] = pid

    def finish(self, rows: list[dict]) -> None:
        self.zip.close()
        os.chmod(self.tmp, 0o644)
        os.replace(self.tmp, self.arrays)
        pairs = {}
        for r in rows:
            if r["status"] not in ("ok", "skipped", "failed"):
                continue  # not run: nothing to keep
            entry = {"status": "failed" if r["status"] == "failed" else "ok", "frames": r["frames"],
                     "ticks": r["ticks"], "poses_sha256": r["poses_sha256"]}
            if r["status"] == "failed":
                entry["error"] = r["error"]
            else:
                entry.update(joint_names=r.get("joint_names"), target_size=r.get("target_size"),
                             arrays=self.ids.get(r["key"]))
            pairs[r["key"]] = entry
        write_json(self.path, {"animesh_batch_golden": GOLDEN_VERSION, "settings": self.settings,
                               "arrays": self.arrays.name, "pairs": pairs}, indent=None)

    def abort(self) -> None:
        self.zip.close()
        Path(self.tmp).unlink(missing_ok=True)


def read_golden(path) -> dict:
    doc = read_json(path, "a golden file is written by `animesh batch --write-golden FILE`")
    if not isinstance(doc, dict) or not isinstance(doc.get("pairs"), dict) or "animesh_batch_golden" not in doc:
        raise FormatError(f"{path}: not an animesh batch golden file")
    if doc["animesh_batch_golden"] != GOLDEN_VERSION:
        raise FormatError(f"{path}: a golden file of another animesh version (it keeps sampled ticks, not every "
                          "tick): write it again with --write-golden")
    arrays = Path(path).parent / str(doc.get("arrays", ""))
    if not arrays.is_file():
        raise UserError(f"{path}: its poses file {arrays} is missing (--write-golden writes both)")
    return doc


def _largest(values: np.ndarray):
    """(value, tick, joint) of the largest entry of a (T, J) array."""
    t, j = np.unravel_index(int(np.argmax(values)), values.shape)
    return float(values[t, j]), int(t), int(j)


class GoldenCheck:
    """Compares each pair's poses with the golden file's, every tick of every joint, as the
    pairs come (:meth:`add`); :meth:`result` then says what differs."""

    def __init__(self, path, golden: dict) -> None:
        self.golden = golden
        self.npz = np.load(Path(path).parent / golden["arrays"], allow_pickle=False)
        self.moves: dict[str, dict] = {}

    def add(self, pair: dict, row: dict, poses: dict | None) -> None:
        g = self.golden["pairs"].get(pair["key"])
        if poses is None or g is None or g.get("status") != "ok" or not g.get("arrays"):
            return
        if row["poses_sha256"] == g["poses_sha256"]:
            self.moves[pair["key"]] = {"same": True}
            return
        if row["ticks"] != g["ticks"] or row.get("joint_names") != g.get("joint_names"):
            return  # not comparable tick by tick: check_golden says how they differ
        gp, gr = self.npz[f"{g['arrays']}_positions"], self.npz[f"{g['arrays']}_rotations"]
        move, mt, mj = _largest(np.linalg.norm(poses["world_positions"] - gp, axis=-1))
        turn, rt, rj = _largest(quat.angle_between(gr, poses["world_rotations"]))
        names = g["joint_names"]
        self.moves[pair["key"]] = {"same": False, "move": move, "move_joint": names[mj], "move_tick": mt,
                                   "turn": turn, "turn_joint": names[rj], "turn_tick": rt,
                                   "size": float(g.get("target_size") or 0.0) or 1.0}

    def close(self) -> None:
        self.npz.close()


def describe_move(m: dict) -> str:
    """The largest move and turn of a pair, in the target's units and relative to its size."""
    move = (f"largest joint move {m['move']:.4g} units ({100 * m['move'] / m['size']:.3g} % of the target's size "
            f"{m['size']:.4g}) at {m['move_joint']} tick {m['move_tick']}" if m["move"] > 0 else "no joint moved")
    turn = (f"largest turn {math.degrees(m['turn']):.3g}° at {m['turn_joint']} tick {m['turn_tick']}"
            if m["turn"] > 0 else "no joint turned")
    return f"{move}; {turn}"


def within(m: dict, tolerance: float) -> bool:
    """A move passes when no joint moved more than ``tolerance`` × the target's size and none
    turned more than ``tolerance`` radians (a turn of that many radians moves a point one body
    size away by that fraction of the body)."""
    return tolerance > 0 and m["move"] <= tolerance * m["size"] and m["turn"] <= tolerance


def check_golden(golden: dict, rows: list[dict], moves: dict, tolerance: float = 0.0):
    """Compare a run with a golden file. Returns (differences, notes): one line each. A pair
    differs when it is missing on either side, its status, tick count or joints changed, or
    its poses changed (with ``tolerance`` > 0: only beyond it, see :func:`within`). ``moves``:
    :attr:`GoldenCheck.moves`."""
    want = golden["pairs"]
    have = {r["key"]: r for r in rows if r["status"] in ("ok", "skipped", "failed")}
    diffs, notes = [], []
    for key in sorted(set(want) | set(have)):
        g, r = want.get(key), have.get(key)
        if g is None:
            diffs.append(f"{key}: new pair, not in the golden file")
            continue
        if r is None:
            diffs.append(f"{key}: in the golden file, not in this run")
            continue
        status = "failed" if r["status"] == "failed" else "ok"
        if status != g["status"]:
            why = f" ({r['error']})" if status == "failed" else ""
            diffs.append(f"{key}: was {g['status']}, now {status}{why}")
            continue
        if status == "failed" or r["poses_sha256"] == g["poses_sha256"]:
            continue
        if r["ticks"] != g["ticks"]:
            diffs.append(f"{key}: {g['ticks']} ticks, now {r['ticks']}")
            continue
        if r.get("joint_names") != g.get("joint_names"):
            diffs.append(f"{key}: the target's joints changed ({len(g.get('joint_names') or [])} joints, "
                         f"now {len(r.get('joint_names') or [])})")
            continue
        m = moves.get(key)
        if m is None:
            diffs.append(f"{key}: poses_sha256 {g['poses_sha256'][:12]} → {r['poses_sha256'][:12]}; "
                         "poses not compared")
            continue
        line = f"{key}: poses_sha256 {g['poses_sha256'][:12]} → {r['poses_sha256'][:12]}; {describe_move(m)}"
        if within(m, tolerance):
            notes.append(line + f", within --tolerance {tolerance:g} ({tolerance * m['size']:.3g} units, "
                                f"{math.degrees(tolerance):.3g}°)")
        else:
            diffs.append(line)
    return diffs, notes
