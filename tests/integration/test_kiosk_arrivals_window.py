"""How long a child who walks up waits to be chosen, on the kiosk as an installation runs it:
the real process with its window on a virtual X display (Xvfb), the ten restless children of
``test_kiosk_arrivals`` (the same stream cut at the same random rows) sent one after the other
as OSCeleton over loopback by a python-osc peer, each walking out once chosen before the next
walks in. Each child's wait is read from the kiosk's own state log (join to select, kiosk
time), so a busy machine slows the test, not the times: at least 8 of the 10 are chosen within
5 s of being seen, and no pump of the arms is read as the skip gesture. The times are printed
(``-s``) for the record."""
from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from support.devtools import wait_until
from support.kiosk_runs import start_window_kiosk, window_kiosk_config

from test_kiosk_screens import free_port, status, xdotool  # the kiosk window tests' own helpers

pytestmark = [pytest.mark.gl, pytest.mark.network, pytest.mark.slow]

PEER = Path(__file__).resolve().parents[1] / "support" / "kiosk_peer.py"


def states(http: int) -> list[str]:
    return [p["state"] for p in (status(http) or {}).get("performers", [])]


def test_ten_arrivals_on_the_kiosk_window_are_chosen_within_5_s(xvfb, tmp_path):
    udp, http = free_port(socket.SOCK_DGRAM), free_port()
    cfg = window_kiosk_config(tmp_path, udp, http, grace=1.5)
    kiosk = start_window_kiosk(cfg, xvfb, tmp_path / "kiosk.stderr")
    peer = None

    def alive() -> None:
        assert kiosk.poll() is None, (tmp_path / "kiosk.stderr").read_text()[-3000:]

    try:
        assert wait_until(lambda: (status(http) or {}).get("screen") == "attract" or kiosk.poll() is not None,
                          timeout=180, step=0.3), "the kiosk did not come up"
        alive()
        assert status(http)["backend"] == "window"
        for i in range(10):
            peer = subprocess.Popen([sys.executable, str(PEER), str(udp), "arrival", "--child", str(i)])
            assert wait_until(lambda: states(http) == ["performing"] or kiosk.poll() is not None, timeout=90,
                              step=0.1), f"child {i + 1} never chosen: {status(http)}"
            alive()
            peer.send_signal(signal.SIGUSR1)  # chosen: the child walks out, the bridge says goodbye
            assert peer.wait(60) == 0
            assert wait_until(lambda: states(http) == [] or kiosk.poll() is not None, timeout=60, step=0.1), \
                f"child {i + 1} left but still performs: {status(http)}"
            alive()
        xdotool(xvfb, "key", "ctrl+shift+q")
        assert kiosk.wait(30) == 0
    finally:
        for p in (peer, kiosk):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
        kiosk.log.close()

    events = [json.loads(line) for line in (tmp_path / "state" / "kiosk-state.jsonl").read_text().splitlines()]
    joins = [e for e in events if e["event"] == "join"]
    chosen = {e["performer"]: e["t"] for e in events if e["event"] == "select"}
    # Ten children, each seen once (their own user id) and chosen once.
    assert len(joins) == 10 and len({e["person"] for e in joins}) == 10, [e["person"] for e in joins]
    assert all(e["performer"] in chosen for e in joins)
    times = [round(chosen[e["performer"]] - e["t"], 2) for e in joins]
    assert not [e for e in events if e["event"] == "cycle"], "a pump was read as the skip gesture"
    soon = sum(t <= 5.0 for t in times)
    print("arrival to chosen (s, kiosk window, OSCeleton over loopback):", times, "within 5 s:", soon, "of", 10)
    assert soon >= 8, times
    assert "Traceback" not in (tmp_path / "kiosk.stderr").read_text()
