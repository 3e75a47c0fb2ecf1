"""What the client writes for a pair a worker has run: its outputs, then its state, each file
atomically, so a pair is on disk whole or not at all and a file appears only while the batch
command runs.

    out_dir/<target>/<motion>.<ext>              the outputs
    out_dir/.animesh-batch/<target>/<motion>.json  {"row": the report row}: written last; a
                                                   resumed batch trusts a pair only with it
    out_dir/.animesh-batch/staging-<token>/        while a batch runs: where workers that see
                                                   the output folder write each output whole,
                                                   under a hidden temporary name

An output reaches its place in one of two ways. A worker that sees the batch's staging folder
(its token file reads the token the pair carries: the same folder, not one of the same name on
another machine) writes the file there and returns its path; the client renames it into place,
so the bytes never cross the network and the client spends no time on them. Otherwise the task
returns the bytes and the client writes them beside their place and renames. Either way only the
client's rename makes an output appear, and the staging folder goes with the batch: a task that
finishes after the batch ended finds no folder to write into.
"""
from __future__ import annotations

import contextlib
import errno
import os
import secrets
import shutil
import socket
import time
from pathlib import Path

import numpy as np

from animesh.app.batch.plan import STATE_DIR, output_path, state_path
from animesh.engine.errors import UserError
from animesh.engine.fileio import STALE_AFTER_S, atomic_write, file_mode, process_gone, write_json

STAGE_PREFIX = "staging-"
REMOVING_PREFIX = "removing-"  # a staging folder being removed (renamed first: see remove_stage)
STAGE_TOKEN_FILE = "token"
STAGE_OWNER_FILE = "owner"  # "HOST PID" of the client whose batch it is


@contextlib.contextmanager
def staging(out_dir):
    """A fresh staging folder inside ``out_dir`` for one batch, removed with everything in it
    when the block ends. Yields {"dir": absolute path, "token": hex} (a pair's ``stage``)."""
    token = secrets.token_hex(8)
    folder = Path(out_dir).resolve() / STATE_DIR / f"{STAGE_PREFIX}{token}"
    try:
        folder.mkdir(parents=True)
        (folder / STAGE_OWNER_FILE).write_text(f"{socket.gethostname()} {os.getpid()}", encoding="utf-8")
        (folder / STAGE_TOKEN_FILE).write_text(token, encoding="ascii")
    except OSError as e:
        raise UserError(f"cannot write {folder}: {e.strerror or e}") from None
    try:
        yield {"dir": str(folder), "token": token}
    finally:
        remove_stage(folder)


def remove_stage(folder: Path) -> None:
    """Remove a staging folder and what it holds. It is renamed first: a task still running on
    a worker (cancelled on an existing cluster, not yet stopped) names the folder by its path,
    so from then on it can create nothing in it, and nothing it writes outlives the removal."""
    gone = folder.with_name(f"{REMOVING_PREFIX}{folder.name}")
    try:
        os.replace(folder, gone)
    except OSError:
        gone = folder
    shutil.rmtree(gone, ignore_errors=True)


def _stale(folder: Path) -> bool:
    """A staging folder whose batch was killed: its client process (on this machine) is gone, or
    it is older than a day (a batch of another machine, or one that never wrote its owner)."""
    try:
        host, _, pid = (folder / STAGE_OWNER_FILE).read_text(encoding="utf-8").partition(" ")
        if host == socket.gethostname() and process_gone(int(pid)):
            return True
    except (OSError, ValueError, UnicodeDecodeError):
        pass
    try:
        return time.time() - folder.stat().st_mtime > STALE_AFTER_S
    except OSError:
        return False


def remove_stale_staging(out_dir) -> int:
    """Remove the staging folders that killed batches left in ``out_dir`` (never a running
    batch's); returns how many."""
    removed = 0
    with contextlib.suppress(OSError):
        for folder in (Path(out_dir) / STATE_DIR).glob(f"{STAGE_PREFIX}*"):
            if folder.is_dir() and _stale(folder):
                shutil.rmtree(folder, ignore_errors=True)
                removed += 1
        for folder in (Path(out_dir) / STATE_DIR).glob(f"{REMOVING_PREFIX}{STAGE_PREFIX}*"):
            if folder.is_dir():  # a removal that a killed client did not finish
                shutil.rmtree(folder, ignore_errors=True)
                removed += 1
    return removed


def stage_visible(stage: dict | None) -> bool:
    """Whether this process sees the batch's staging folder itself (its token file holds the
    token): what a worker checks before it writes there."""
    if not stage:
        return False
    try:
        with open(os.path.join(stage["dir"], STAGE_TOKEN_FILE), encoding="ascii") as fh:
            return fh.read() == stage["token"]
    except (OSError, UnicodeDecodeError):
        return False


def _place(staged: str, path: Path) -> None:
    """Rename a staged output onto ``path`` (made readable as a file written here would be; an
    existing file's permissions kept). Across file systems it is copied beside and renamed."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        os.chmod(staged, file_mode(path))
        os.replace(staged, path)
    except OSError as e:
        if e.errno != errno.EXDEV:
            raise UserError(f"cannot write {path}: {e.strerror or e}") from None
        with open(staged, "rb") as src:
            atomic_write(path, lambda fh: shutil.copyfileobj(src, fh))
        os.unlink(staged)


def discard(result: dict) -> None:
    """Remove the files a task staged for a result that will not be written."""
    for staged in (result.get("staged") or {}).values():
        with contextlib.suppress(OSError):
            os.unlink(staged)


def write_pair(pair: dict, result: dict) -> dict:
    """Write a finished task's outputs (its bytes, or rename the files it staged) and state;
    returns its row with ``outputs`` (paths relative to out_dir) and ``finished_at`` (Unix time,
    when the outputs were whole) added. A failed pair keeps no outputs of an earlier run (they
    no longer match its inputs)."""
    row = dict(result["row"])
    if row["status"] != "ok":
        discard(result)
        remove_outputs(pair)
        return dict(row, outputs=[])
    staged = result.get("staged") or {}
    written = []
    for fmt in pair["formats"]:
        path = output_path(pair, fmt)
        if fmt in staged:
            _place(staged[fmt], path)
        else:
            data = result["files"][fmt]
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
