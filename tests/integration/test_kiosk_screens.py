"""``animesh kiosk`` as an installation runs it: the real process, full screen on a
virtual X display (Xvfb), fed by an OSCeleton stream from a python-osc peer on loopback —
children arriving, choosing, performing, two at once, leaving, a NaN flood, the bridge killed
and started again. Each screen is checked by what the X display shows (the whole screen, read
back) and by the kiosk's state log; the status endpoint is what the test watches; the exit
chord, pressed with real X key events (xdotool), is the only way out."""
from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from support.kiosk_runs import start_window_kiosk
from support.xscreen import screenshot

pytestmark = [pytest.mark.gl, pytest.mark.network, pytest.mark.slow]

PEER = Path(__file__).resolve().parents[1] / "support" / "kiosk_peer.py"
BLUE, GREEN = np.array([47, 125, 255]), np.array([47, 208, 90])


def free_port(kind=socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def status(port: int) -> dict | None:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/status", timeout=1.0) as r:
            return json.loads(r.read())
    except (OSError, ValueError):
        return None


def near(img: np.ndarray, colour, tol: int = 40) -> np.ndarray:
    return np.abs(img.astype(int) - np.asarray(colour)).max(axis=2) <= tol


def xdotool(display: str, *args) -> str:
    return subprocess.run(["xdotool", *args], env=dict(os.environ, DISPLAY=display), capture_output=True,
                          text=True, timeout=20).stdout


def _luminance(rgb) -> float:
    c = np.asarray(rgb, float)
    c = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return float(c @ [0.2126, 0.7152, 0.0722])


def tint_contrast(rgb255, material) -> float:
    """WCAG contrast ratio between a material and a colour blended into it at 65 % (the
    faintest tint of a part being chosen), written out here from the WCAG 2 definition."""
    blend = 0.35 * np.asarray(material) + 0.65 * np.asarray(rgb255) / 255.0
    lo, hi = sorted((_luminance(blend), _luminance(material)))
    return (hi + 0.05) / (lo + 0.05)


def check_screen(name: str, img: np.ndarray, bar) -> None:
    """What each screen must show, as the viewer sees it (800 x 600: the 480 x 270 picture
    scaled to 800 x 450 between two bars)."""
    h, w, _ = img.shape
    assert (h, w) == (600, 800)
    pic = img[75:525]
    if name not in ("nap", "come_closer"):
        # Full screen: the bars are the picture's own colour, not the X desktop (black).
        assert near(img[:60], bar, 3).mean() > 0.99 and near(img[-60:], bar, 3).mean() > 0.99
    blueish = (pic[..., 2].astype(int) - pic[..., 0] > 60) & (pic[..., 2] > 120)
    if name == "attract":
        panel = pic[330:450, 200:600]
        assert (panel.min(axis=2) > 220).mean() > 0.4          # the invitation's white panel
        assert near(panel, (255, 122, 89), 30).sum() > 100        # the waving child's shirt
        blueish[330:450, 200:600] = False                         # (the drawn child wears blue trousers)
        assert blueish.sum() < 50                                 # nobody's colour anywhere else
    elif name in ("choosing", "performing"):
        assert near(pic, BLUE, 45).sum() > 150                    # the child's figure (and ring)
        assert near(pic, GREEN, 45).sum() < 20
        cue = pic[8:85, 15:200]                                    # the top left corner of the picture
        if name == "choosing":
            # The cue: a white panel, a drawn child (the orange shirt), the word (dark ink).
            assert (cue.min(axis=2) > 200).mean() > 0.4
            assert near(cue, (255, 122, 89), 35).sum() > 30 and (cue.max(axis=2) < 90).sum() > 80
        else:
            assert (cue.min(axis=2) > 200).mean() < 0.05          # chosen: the cue is gone
        assert (pic[330:450, 200:600].min(axis=2) > 220).mean() < 0.05  # no invitation
        if name == "performing":
            # The tentacles the child drives, tinted in their colour across the creature.
            creature = blueish[: int(0.8 * 450)]
            assert creature[:, :370].sum() > 300 and creature[:, 430:].sum() > 300  # both, left and right
    elif name == "together":
        assert near(pic, BLUE, 45).sum() > 150
    elif name == "come_closer":
        warm = (img[..., 0] > 200) & (img[..., 1] > 140) & (img[..., 2] < 220)
        assert warm.mean() > 0.6                                  # the whole screen: the day picture
    elif name == "nap":
        night = (img[..., 2].astype(int) - img[..., 0] > 25) & (img[..., 0] < 70)
        assert night.mean() > 0.6                                 # the whole screen: the night
        assert near(img, (255, 233, 138), 30).sum() > 500         # the moon


@pytest.fixture
def kiosk_config(tmp_path):
    udp, http = free_port(socket.SOCK_DGRAM), free_port()
    cfg = tmp_path / "kiosk.toml"
    cfg.write_text(f"""
[kiosk]
state_dir = "{tmp_path / 'state'}"
grace_seconds = 1.5
attract_after_seconds = 3.0
[screen]
width = 480
height = 270
fps = 15
[status]
listen = "127.0.0.1:{http}"
[watchdog]
stall_seconds = 6.0
[[device]]
route = "osceleton"
port = {udp}
nap_after_seconds = 2.5
""")
    return cfg, udp, http


def test_every_screen_on_a_live_bridge_stream(xvfb, kiosk_config, tmp_path):
    if shutil.which("xdotool") is None:
        pytest.fail("xdotool is not installed: `bash setup.sh --test` installs it")
    cfg, udp, http = kiosk_config
    kiosk = start_window_kiosk(cfg, xvfb, tmp_path / "kiosk.stderr")
    peer = None
    shots: dict[str, np.ndarray] = {}
    try:
        deadline = time.monotonic() + 120
        while (s := status(http)) is None or s.get("screen") != "attract":
            assert kiosk.poll() is None, (tmp_path / "kiosk.stderr").read_text()
            assert time.monotonic() < deadline, "the kiosk did not come up"
            time.sleep(0.2)
        assert s["backend"] == "window"
        win = xdotool(xvfb, "search", "--name", "animesh kiosk").split()
        assert win, "no kiosk window"
        geo = xdotool(xvfb, "getwindowgeometry", win[0])
        assert "800x600" in geo, geo  # the whole screen
        time.sleep(1.0)
        shots["attract"] = screenshot(xvfb)
        bar = shots["attract"][5, 5].astype(int)
        started = time.monotonic()
        peer = subprocess.Popen([sys.executable, str(PEER), str(udp), "screens"])
        killed_at = None
        want = ["choosing", "performing", "together", "come_closer", "nap"]
        colours = []
        deadline = time.monotonic() + 120
        while want or killed_at is None or "after_nap" not in shots:
            assert time.monotonic() < deadline, f"screens not seen: {want}; last status {s}"
            assert kiosk.poll() is None, (tmp_path / "kiosk.stderr").read_text()
            s = status(http) or {}
            screen = s.get("screen")
            if screen in want and s.get("screen_since", 0) >= 0.5:
                shots[screen] = screenshot(xvfb)
                want.remove(screen)
                if screen == "together":
                    colours = [p["colour"] for p in s["performers"]]
            if killed_at is None and "come_closer" in shots and screen == "performing":
                peer.send_signal(signal.SIGKILL)  # the bridge dies under a child in mid-view
                peer.wait()
                killed_at = time.monotonic()
            if killed_at is not None and "nap" in shots and peer.poll() is not None:
                # The bridge comes back, with new user ids, the child still there.
                peer = subprocess.Popen([sys.executable, str(PEER), str(udp), "screens", "--from",
                                         str(time.monotonic() - started), "--users-from", "1000"])
            if "nap" in shots and screen in ("choosing", "performing") and peer.poll() is None:
                shots["after_nap"] = screenshot(xvfb)
            time.sleep(0.1)
        for name, img in shots.items():
            Image.fromarray(img).save(tmp_path / f"screen-{name}.png")
        for name, img in shots.items():
            if name != "after_nap":
                check_screen(name, img, bar)
        # Figures where the children stand, as in a mirror: the first (x = -0.5 m) on the left,
        # the second (x = +0.5 m) on the right, each in a colour that shows on the squid.
        assert len(colours) == 2
        rgb = [np.array([int(c[i:i + 2], 16) for i in (1, 3, 5)]) for c in colours]
        feet = shots["together"][525 - 35:525 - 5]  # the legs: below where the tentacles reach
        for colour, mine, other in ((rgb[0], slice(0, 400), slice(400, 800)), (rgb[1], slice(400, 800), slice(0, 400))):
            here, there = near(feet[:, mine], colour, 40).sum(), near(feet[:, other], colour, 40).sum()
            assert here > 15 and here > 4 * there, (colour, here, there)
        squid = np.array([0.897, 0.518, 0.433])  # the squid's mean vertex colour
        assert all(tint_contrast(c, squid) >= 1.3 for c in rgb), colours
        # Escape and other keys do nothing; the exit chord ends it, with status 0.
        xdotool(xvfb, "windowfocus", "--sync", win[0])
        xdotool(xvfb, "key", "Escape", "q", "ctrl+q", "alt+F4")
        time.sleep(1.0)
        assert kiosk.poll() is None
        xdotool(xvfb, "key", "ctrl+shift+q")
        assert kiosk.wait(20) == 0
    finally:
        for p in (peer, kiosk):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
        kiosk.log.close()
    state = tmp_path / "state"
    events = [json.loads(line) for line in (state / "kiosk-state.jsonl").read_text().splitlines()]
    seen = [e["screen"] for e in events if e["event"] == "screen"]
    # The state log says the same story, in order.
    order = ["attract", "choosing", "performing", "together", "attract", "come_closer", "nap", "choosing"]
    it = iter(seen)
    assert all(name in it for name in order), seen
    sel = [e for e in events if e["event"] == "select"]
    assert set(sel[0]["part"]) == {"tentacle0_11", "tentacle1_11"}        # arms out: the tentacles
    assert all(n.startswith("arm") for n in sel[1]["part"])               # arms down: two arms
    # Half hidden for a second (an occlusion) is not leaving: the first child played on to the end.
    joined = next(e["t"] for e in events if e["event"] == "join" and e["performer"] == "p1")
    left = [e["t"] for e in events if e["event"] == "leave" and e["performer"] == "p1"]
    assert len(left) == 1 and left[0] - joined > 20.0, [e for e in events if e["event"] in ("join", "leave", "hint")]
    nap = next(e for e in events if e["event"] == "screen" and e["screen"] == "nap")
    assert "silent" in nap["reason"]
    run = json.loads((state / "run.json").read_text())
    assert run["ended"]["code"] == 0 and "exit keys" in run["ended"]["why"]
    assert "Traceback" not in (tmp_path / "kiosk.stderr").read_text()
