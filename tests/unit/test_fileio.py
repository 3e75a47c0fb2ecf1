"""Atomic saves (engine/fileio.py): the target is never torn, the temporary file goes
away on every exit the process sees, and one left by a killed process is removed at the next
save of the same target."""
import os
import signal
import subprocess
import sys
import time

import pytest

from animesh.engine.errors import UserError
from animesh.engine.fileio import TEMP_MARK, atomic_write, remove_stale_temps
from support.slow_save import child_code


def _temps(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def _start_slow_save(target):
    proc = subprocess.Popen([sys.executable, "-c", child_code(target)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    started = target.with_name(target.name + ".started")
    deadline = time.monotonic() + 60
    while not started.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the child never reached its save"
        time.sleep(0.02)
    started.unlink()
    return proc


def test_an_error_or_ctrl_c_inside_the_save_removes_the_temporary_file(tmp_path):
    target = tmp_path / "t.bin"
    target.write_bytes(b"old")
    for exc in (ValueError("boom"), KeyboardInterrupt()):
        def save(fh, exc=exc):
            fh.write(b"partial")
            raise exc
        with pytest.raises(type(exc)):
            atomic_write(target, save)
        assert target.read_bytes() == b"old" and _temps(tmp_path) == []


def test_a_killed_save_leaves_the_target_whole_and_the_next_save_removes_its_temp(tmp_path):
    target = tmp_path / "t.bin"
    target.write_bytes(b"old")
    for _ in range(2):
        proc = _start_slow_save(target)
        proc.kill()
        proc.wait()
    left = _temps(tmp_path)  # the second save removed the first one's: one stays, not two
    assert len(left) == 1 and left[0].startswith(f".t.bin{TEMP_MARK}"), left
    assert target.read_bytes() == b"old"
    atomic_write(target, lambda fh: fh.write(b"new"))
    assert target.read_bytes() == b"new" and _temps(tmp_path) == []


def test_sigterm_through_the_cli_removes_the_temporary_file(tmp_path):
    target = tmp_path / "t.bin"
    target.write_bytes(b"old")
    proc = _start_slow_save(target)
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=30)
    assert proc.returncode == 128 + signal.SIGTERM
    assert target.read_bytes() == b"old" and _temps(tmp_path) == []


def test_only_our_stale_temporaries_of_that_target_are_removed(tmp_path):
    target = tmp_path / "t.bin"
    mine_live = tmp_path / f".t.bin{TEMP_MARK}{os.getpid()}-abc.tmp"   # a save in progress here
    dead = tmp_path / f".t.bin{TEMP_MARK}{2 ** 22 + 5}-abc.tmp"         # no such process
    other_target = tmp_path / f".u.bin{TEMP_MARK}{2 ** 22 + 5}-abc.tmp"
    not_ours = tmp_path / ".t.bin.something.tmp"
    old_style = tmp_path / ".animesh-k2j4h5.tmp"
    young_old_style = tmp_path / ".animesh-zz9.tmp"
    for p in (mine_live, dead, other_target, not_ours, old_style, young_old_style):
        p.write_bytes(b"x")
    hour_ago = time.time() - 7200
    os.utime(old_style, (hour_ago, hour_ago))
    removed = {p.name for p in remove_stale_temps(target)}
    assert removed == {dead.name, old_style.name}
    assert all(p.exists() for p in (mine_live, other_target, not_ours, young_old_style))


def test_a_save_that_cannot_write_is_one_user_error(tmp_path):
    (tmp_path / "file").write_bytes(b"")
    with pytest.raises(UserError, match="cannot write"):
        atomic_write(tmp_path / "file" / "x.bin", lambda fh: fh.write(b"x"))


def test_an_existing_files_permissions_are_kept(tmp_path):
    target = tmp_path / "t.bin"
    target.write_bytes(b"old")
    os.chmod(target, 0o600)
    atomic_write(target, lambda fh: fh.write(b"new"))
    assert target.stat().st_mode & 0o777 == 0o600
