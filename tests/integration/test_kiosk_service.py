"""Keeping the kiosk running: the systemd unit it prints, the stall detector that
exits non-zero so the unit restarts it, the run record that says why it last restarted, and
the technician's status endpoint — the real ``animesh kiosk`` process, headless, on simulated
visitors."""
from __future__ import annotations

import configparser
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request

import pytest

from animesh.app.kiosk.service import STALL_EXIT, StallDetector

pytestmark = pytest.mark.slow


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def get(port: int, path: str = "/status"):
    with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=2.0) as r:
        return r.status, json.loads(r.read())


def write_config(tmp_path, port: int, stall: float = 2.0):
    cfg = tmp_path / "kiosk.toml"
    cfg.write_text(f'[kiosk]\nstate_dir = "{tmp_path / "state"}"\n[status]\nlisten = "127.0.0.1:{port}"\n'
                   f'[watchdog]\nstall_seconds = {stall}\n[screen]\nwidth = 320\nheight = 180\nfps = 15\n')
    return cfg


def kiosk(cfg, *args):
    env = dict(os.environ, ANIMESH_HEADLESS="1")
    env.pop("DISPLAY", None)
    return subprocess.Popen([sys.executable, "-m", "animesh.app.cli", "kiosk", "--config", str(cfg), "--headless",
                             "--simulate", "5", *map(str, args)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_status(port: int, proc, timeout: float = 300.0) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()
        try:
            snap = get(port)[1]
            if snap:
                return snap
        except (OSError, ValueError):
            pass
        time.sleep(0.2)
    raise AssertionError("the status endpoint never answered")


def test_the_printed_unit_restarts_on_failure_after_the_display(tmp_path, run_cli):
    cfg = write_config(tmp_path, free_port())
    for scope, target, wanted in (("user", "graphical-session.target", "default.target"),
                                  ("system", "graphical.target", "graphical.target")):
        rc, out, err = run_cli("kiosk", "--config", cfg, "--print-service", "--scope", scope)
        assert rc == 0, err
        unit = configparser.ConfigParser(interpolation=None, strict=False)
        unit.optionxform = str
        unit.read_string(out)
        assert target in unit["Unit"]["After"] and unit["Unit"]["StartLimitIntervalSec"] == "0"
        svc = unit["Service"]
        assert svc["Restart"] == "on-failure"
        exe, *argv = svc["ExecStart"].split()
        assert os.access(exe, os.X_OK) and argv == ["kiosk", "--config", str(cfg.resolve())]
        assert unit["Install"]["WantedBy"] == wanted  # a bare X session reaches no graphical-session.target
        env = dict(line.split("=", 2)[1:] for line in out.splitlines() if line.startswith("Environment="))
        assert env.get("DISPLAY") and env.get("XAUTHORITY"), out  # what a bare X session lacks
        path = tmp_path / f"animesh-kiosk-{scope}.service"
        path.write_text(out)
        if shutil.which("systemd-analyze"):  # systemd's own reading of it, where systemd is
            r = subprocess.run(["systemd-analyze", "verify", str(path)], capture_output=True, text=True, timeout=60)
            assert r.returncode == 0, r.stderr
            assert path.name not in r.stderr, r.stderr


def test_a_stalled_frame_loop_exits_3_and_the_next_start_says_why(tmp_path):
    port = free_port()
    cfg = write_config(tmp_path, port)
    p = kiosk(cfg, "--test-stall", 4)
    wait_status(port, p)
    out, err = p.communicate(timeout=120)
    assert p.returncode == STALL_EXIT, err
    assert "stall" in err and "Traceback" not in err and err.count("\n") <= 3
    run = json.loads((tmp_path / "state" / "run.json").read_text())
    assert run["ended"]["code"] == STALL_EXIT and run["ended"]["why"].startswith("stall: the frame loop stopped")
    # The service starts it again: the new run knows.
    p = kiosk(cfg, "--seconds", 30)
    try:
        snap = wait_status(port, p)
        assert snap["restarts"] == 1 and snap["last_restart"]["why"].startswith("stall")
        # The endpoint: JSON on loopback, /status only.
        with pytest.raises(urllib.error.HTTPError):
            get(port, "/other")
        for key in ("uptime_s", "visits_today", "performers", "devices", "faults", "last_restart", "screen"):
            assert key in snap
        # A kill leaves no end behind: the next start calls it a death.
        p.send_signal(signal.SIGKILL)
        p.wait(20)
    finally:
        if p.poll() is None:
            p.kill()
    p = kiosk(cfg, "--seconds", 30)
    try:
        snap = wait_status(port, p)
        assert snap["restarts"] == 2 and "died without a word" in snap["last_restart"]["why"]
        p.send_signal(signal.SIGTERM)  # systemctl stop: a clean end, status 0, no restart next time
        assert p.wait(30) == 0
    finally:
        if p.poll() is None:
            p.kill()
    run = json.loads((tmp_path / "state" / "run.json").read_text())
    assert run["ended"] == {**run["ended"], "code": 0} and "SIGTERM" in run["ended"]["why"]


def test_the_stall_detector_fires_only_when_the_beats_stop():
    fired = []
    d = StallDetector(0.3, on_stall=fired.append, poll=0.02)
    d.start()
    beats = [time.monotonic()]
    for _ in range(20):  # beating every 50 ms for a second: no stall
        d.beat()
        beats.append(time.monotonic())
        time.sleep(0.05)
    fired_while_beating = list(fired)
    beats.append(time.monotonic())
    longest_gap = max(b - a for a, b in zip(beats, beats[1:]))
    if longest_gap < 0.3:  # a busy machine may have held this thread longer: then firing was right
        assert not fired_while_beating, f"fired ({fired_while_beating}) though no gap between beats reached 0.3 s"
    stopped = time.monotonic()
    while not fired:  # the beats stopped: it fires (whenever this machine lets its thread run)
        assert time.monotonic() - stopped < 60, "no stall reported 60 s after the beats stopped"
        time.sleep(0.02)
    assert len(fired) == 1 and fired[-1] > 0.3
    d.stop()


def test_without_a_screen_it_exits_with_one_line_so_the_service_tries_again(tmp_path, run_cli):
    cfg = write_config(tmp_path, free_port())
    env_display = os.environ.pop("DISPLAY", None)
    try:
        rc, out, err = run_cli("kiosk", "--config", cfg, timeout=120)
    finally:
        if env_display is not None:
            os.environ["DISPLAY"] = env_display
    assert rc == 2 and err.count("\n") == 1 and "no screen" in err and "--headless" in err
