"""What the client writes for a pair a worker has run: its outputs, then its state, each file
atomically (written beside its place, then renamed), so a pair is on disk whole or not at all
and a file appears only while the batch command runs.

    out_dir/<target>/<motion>.<ext>              the outputs
    out_dir/.animesh-batch/<target>/<motion>.json  {"row": the report row}: written last; a
                                                   resumed batch trusts a pair only with it
"""
from __future__ import annotations

import time

import numpy as np

from animesh.app.batch.plan import output_path, state_path
from animesh.engine.fileio import atomic_write, write_json


def write_pair(pair: dict, result: dict) -> dict:
    """Write a finished task's outputs and state; returns its row with ``outputs`` (paths relative
    to out_dir) and ``finished_at`` (Unix time, when the outputs were whole) added. A failed pair
    keeps no outputs of an earlier run (they no longer match its inputs)."""
    row = dict(result["row"])
    if row["status"] != "ok":
        remove_outputs(pair)
        return dict(row, outputs=[])
    written = []
    for fmt in pair["formats"]:
        data = result["files"][fmt]
        path = output_path(pair, fmt)
        atomic_write(path, lambda fh, data=data: fh.write(data))
        written.append(str(path.relative_to(pair["out_dir"])))
    row.update(outputs=written, finished_at=round(time.time(), 3))
    write_json(state_path(pair), {"row": row}, indent=None)
    return row


def remove_outputs(pair: dict) -> None:
    for path in [state_path(pair)] + [output_path(pair, f) for f in pair["formats"]]:
        path.unlink(missing_ok=True)


def stored_poses(pair: dict) -> dict | None:
    """The poses of a pair done earlier, read back from its npz output (None without one)."""
    if "npz" not in pair["formats"]:
        return None
    try:
        with np.load(output_path(pair, "npz")) as z:
            return {"world_positions": np.asarray(z["world_positions"], np.float64),
                    "world_rotations": np.asarray(z["world_rotations"], np.float64)}
    except (OSError, ValueError, KeyError):
        return None
