"""``animesh kiosk --check`` tries what the kiosk will need (folders it writes, ports it binds,
devices, creatures and attract streams) and refuses with exit 2 and one line naming the key of
each thing that cannot work; an empty config is said out loud."""
from __future__ import annotations

import os
import shutil
import socket
import subprocess

import pytest


def _free(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _config(tmp_path, body: str = "", state=None, status=None, device_port=None) -> str:
    """A config on free ports unless the test names its own."""
    state = state if state is not None else tmp_path / "state"
    status = status if status is not None else f"127.0.0.1:{_free(socket.SOCK_STREAM)}"
    head = f'[kiosk]\nstate_dir = "{state}"\n[status]\nlisten = "{status}"\n'
    if "[[device]]" not in body:
        port = device_port if device_port is not None else _free(socket.SOCK_DGRAM)
        body += f'\n[[device]]\nroute = "osceleton"\nport = {port}\n'
    p = tmp_path / "kiosk.toml"
    p.write_text(head + body)
    return str(p)


def _refused(run_cli, path, says):
    rc, out, err = run_cli("kiosk", "--config", path, "--check")
    assert rc == 2, (out, err)
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert says in err, err
    return err


def test_a_good_config_is_ok_and_says_what_it_tried(tmp_path, run_cli):
    rc, out, err = run_cli("kiosk", "--config", _config(tmp_path), "--check")
    assert rc == 0, err
    assert "can be served" in out and "ready to listen on UDP" in out and "ok (1 creatures, 1 devices" in out
    assert not (tmp_path / "state").exists() or not any((tmp_path / "state").iterdir())  # probes leave nothing


def test_an_empty_config_is_said_out_loud(tmp_path, run_cli):
    p = tmp_path / "empty.toml"
    p.write_text("")
    rc, out, err = run_cli("kiosk", "--config", p, "--check")
    # The default ports may be taken on a shared machine; either way the emptiness is said.
    assert "sets no key: every key is at its default" in out + err


def test_taken_ports_are_refused_by_name(tmp_path, run_cli):
    tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        tcp.bind(("127.0.0.1", 0))
        tcp.listen()
        udp.bind(("127.0.0.1", 0))
        path = _config(tmp_path, status=f"127.0.0.1:{tcp.getsockname()[1]}", device_port=udp.getsockname()[1])
        err = _refused(run_cli, path, "[status] listen")
        assert "another program has it" in err
        assert f"[[device]] 1 port: cannot listen on UDP 127.0.0.1:{udp.getsockname()[1]}" in err
    finally:
        tcp.close()
        udp.close()
    # Released: the same config is fine.
    rc, out, err = run_cli("kiosk", "--config", path, "--check")
    assert rc == 0, err


def test_a_state_dir_that_is_a_file(tmp_path, run_cli):
    f = tmp_path / "afile"
    f.write_text("x")
    _refused(run_cli, _config(tmp_path, state=f), "[kiosk] state_dir: ")


def _lock(folder) -> bool:
    """Make ``folder`` unwritable: read-only for a user, immutable for root (chattr)."""
    if os.geteuid() != 0:
        os.chmod(folder, 0o555)
        return True
    if shutil.which("chattr") is None:
        return False
    return subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode == 0


def _unlock(folder) -> None:
    if os.geteuid() == 0:
        subprocess.run(["chattr", "-i", str(folder)], capture_output=True)
    os.chmod(folder, 0o755)


def test_a_state_dir_and_a_log_folder_that_cannot_be_written(tmp_path, run_cli):
    state, logs = tmp_path / "ro", tmp_path / "logs"
    state.mkdir()
    logs.mkdir()
    if not (_lock(state) and _lock(logs)):
        pytest.fail("cannot make a folder unwritable here (no chattr for root)")
    try:
        _refused(run_cli, _config(tmp_path, state=state), "[kiosk] state_dir: cannot write in")
        _refused(run_cli, _config(tmp_path, '[log]\nfile = "' + str(logs / "k.log") + '"\n'),
                 "[log] file: cannot write in")
    finally:
        _unlock(state)
        _unlock(logs)


def test_an_address_that_is_no_address(tmp_path, run_cli):
    _refused(run_cli, _config(tmp_path, status="256.1.1.1:80"), "[status] listen 256.1.1.1:80")


def test_two_devices_on_one_port(tmp_path, run_cli):
    port = _free(socket.SOCK_DGRAM)
    body = "".join(f'[[device]]\nroute = "{r}"\nport = {port}\n' for r in ("osceleton", "nimate"))
    _refused(run_cli, _config(tmp_path, body), f"[[device]] 2 port {port}: [[device]] 1 listens on it too")


def test_an_attract_stream_that_is_no_stream(tmp_path, run_cli):
    _refused(run_cli, _config(tmp_path, '[[creature]]\nattract_stream = "/dev/zero"\n'),
             "[[creature]] 1 attract_stream:")


def test_a_broken_gltf_creature(tmp_path, run_cli):
    glb = tmp_path / "broken.glb"
    glb.write_bytes(b"glTF\x02\x00\x00\x00" + os.urandom(64))
    gltf = tmp_path / "broken.gltf"
    gltf.write_text('{"asset": {"version": "2.0"}, "nodes": [{"children": [7]}]}')
    for f in (glb, gltf):
        _refused(run_cli, _config(tmp_path, f'[[creature]]\ntarget = "{f}"\n'), "[[creature]] 1 target:")


def test_a_stall_time_past_any_use(tmp_path, run_cli):
    _refused(run_cli, _config(tmp_path, "[watchdog]\nstall_seconds = 1e300\n"),
             "[watchdog] stall_seconds must be a number <= 600")
