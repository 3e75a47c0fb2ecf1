"""Small file helpers whose failures are a user's one-line FormatError or UserError.

Saves are atomic: :func:`atomic_write` writes a temporary file beside the target and renames it
over the target, so a reader sees the old file or the new one, never a torn one. The temporary
file is named ``.{target name}.animesh-{pid}-{random}.tmp``; it is removed on every way out of the
save that Python sees (an error, Ctrl-C, SIGTERM through the CLI), and one left behind by a
process that was killed outright (SIGKILL, a power cut) is removed by the next save of the same
target, once its process is gone.
"""
from __future__ import annotations

import json
import os
import re
import stat
import tempfile
import time
from pathlib import Path

from animesh.engine.errors import FormatError, UserError

# The process's umask, read once: mkstemp makes files private and we want plain open()'s mode.
_UMASK = os.umask(0)
os.umask(_UMASK)

TEMP_MARK = ".animesh-"
# A temp file this old is stale even if a process with its pid runs (the pid was reused).
STALE_AFTER_S = 24 * 3600.0
# Temp files of saves before the pid was part of the name (``.animesh-XXXX.tmp``): stale by age.
_LEGACY_TEMP = re.compile(r"^\.animesh-[A-Za-z0-9_]+\.tmp$")
_LEGACY_STALE_AFTER_S = 3600.0


MAX_JSON_BYTES = 256 << 20  # of one JSON file (a day-long session script is a few MB)


def read_json(path, hint: str = ""):
    """The JSON document in ``path``; FormatError naming the file (and ``hint``) otherwise. Only a
    regular file of at most MAX_JSON_BYTES is read (``/dev/zero`` never ends)."""
    try:
        with open(path, encoding="utf-8") as fh:
            st = os.fstat(fh.fileno())
            if not stat.S_ISREG(st.st_mode):
                raise FormatError(f"{path}: not a regular file")
            if st.st_size > MAX_JSON_BYTES:
                raise FormatError(f"{path}: {st.st_size} bytes, over the limit of {MAX_JSON_BYTES} for a JSON file")
            return json.load(fh)
    except OSError as err:
        raise FormatError(f"{path}: cannot read: {err.strerror or err}") from None
    except (ValueError, RecursionError) as err:  # RecursionError: nesting deeper than Python's stack
        what = err if isinstance(err, ValueError) else "nested too deeply"
        raise FormatError(f"{path}: not JSON ({what}){'; ' + hint if hint else ''}") from None


def _temp_prefix(path: Path) -> str:
    return f".{path.name}{TEMP_MARK}{os.getpid()}-"


def process_gone(pid: int) -> bool:
    """Whether no process of this machine has ``pid`` (a pid out of range counts as gone)."""
    if not 0 < pid <= 1 << 22:  # Linux's largest pid_max; 0 would signal our own group
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # another user's process
        return False
    return False


def remove_stale_temps(path) -> list[Path]:
    """Remove the temporary files that earlier saves of ``path`` left behind when their process
    was killed: those whose process is gone or that are older than a day. Returns what was
    removed (a file that cannot be removed is left alone)."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    head = f".{path.name}{TEMP_MARK}"
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        name = entry.name
        if name.startswith(head) and name.endswith(".tmp"):
            pid_text = name[len(head):].split("-", 1)[0]
            try:
                stale = process_gone(int(pid_text)) or now - entry.stat().st_mtime > STALE_AFTER_S
            except (ValueError, OSError):
                continue
        elif _LEGACY_TEMP.match(name):
            try:
                stale = now - entry.stat().st_mtime > _LEGACY_STALE_AFTER_S
            except OSError:
                continue
        else:
            continue
        if stale and entry.is_file(follow_symlinks=False):
            try:
                os.unlink(entry.path)
                removed.append(Path(entry.path))
            except OSError:
                pass
    return removed


def file_mode(path) -> int:
    """The permissions a file written over ``path`` gets: the existing file's, else what the
    umask gives a new file."""
    try:
        return os.stat(path).st_mode & 0o777
    except OSError:
        return 0o666 & ~_UMASK


def atomic_write(path, save, durable: bool = False) -> Path:
    """Write ``path`` through ``save(binary file)`` into a temporary file beside it, then rename:
    a crash or an error mid-write leaves any old file as it was. The folder is made if missing;
    an existing file's permissions are kept. ``durable``: fsync the file and its folder, so the
    new content survives a power cut once this returns. Failures are a UserError naming the path."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(path)
        fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(path), suffix=".tmp", dir=folder)
    except OSError as e:
        raise UserError(f"cannot write {path}: {e.strerror or e}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            save(fh)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        os.chmod(tmp, file_mode(path))
        os.replace(tmp, path)
    except OSError as e:
        raise UserError(f"cannot write {path}: {e.strerror or e}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    if durable:
        try:
            dfd = os.open(folder, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
        except OSError:
            pass
    return path


def write_json(path, obj, indent: int | None = 1) -> Path:
    """``obj`` as JSON in ``path``, atomically."""
    data = json.dumps(obj, indent=indent).encode()
    return atomic_write(path, lambda fh: fh.write(data))
