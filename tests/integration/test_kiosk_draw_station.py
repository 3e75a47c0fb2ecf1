"""The drawing station end to end, as a child meets it: the real ``animesh kiosk`` process, its
window full screen on a virtual X display (Xvfb), ``[draw] enabled``. The mouse is real X input
(xdotool, as a touch screen's events reach the window): a press on the attract screen's button,
then three strokes drawn with the button held — a body, an arm either side touching it — and a
press on the tick. The child then steps up in front of the sensor (an OSCeleton stream from a
python-osc peer on loopback), holds arms out and swings them.

What must be true: the drawing is built into a creature of its own (its three parts, its
joints; saved for the day), the child who drew it gets it, arms out pick the two arms drawn,
and those arms move with the child — read where an audience reads it, the kiosk's audience
WebSocket, whose frames carry every joint's skinning matrix."""
from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from animesh.app.kiosk.drawing import PART_COLOURS, DrawingStation
from animesh.app.session.core import Session
from support.devtools import wait_until
from support.kiosk_runs import start_window_kiosk, window_kiosk_config
from support.xscreen import screenshot

from test_kiosk_pauses import Watcher  # the kiosk tests' own helpers
from test_kiosk_screens import free_port, near, status, xdotool

pytestmark = [pytest.mark.gl, pytest.mark.network, pytest.mark.slow]

PEER = Path(__file__).resolve().parents[1] / "support" / "kiosk_peer.py"
W, H = 480, 270          # the kiosk's picture, scaled to the 800 x 600 screen
SCALE, TOP = 800 / W, 75  # 800 x 450 between two bars of 75


def on_screen(x: float, y: float) -> tuple[int, int]:
    """Frame pixels to the X screen's."""
    return int(round(x * SCALE)), int(round(TOP + y * SCALE))


def ellipse(cx, cy, rx, ry, n=40):
    a = np.linspace(0.0, 2 * np.pi, n + 1)  # back to where it started: a closed outline
    return np.stack([cx + rx * np.cos(a), cy + ry * np.sin(a)], axis=1)


def creature_strokes(st: DrawingStation) -> list[np.ndarray]:
    """A round body in the middle of the paper and a long arm either side, overlapping it."""
    c = st.canvas
    cx, cy = 0.5 * (c[0] + c[2]), 0.5 * (c[1] + c[3])
    body = ellipse(cx, cy, 0.17 * H, 0.13 * H)
    return [body] + [ellipse(cx + sx * 0.31 * H, cy - 0.03 * H, 0.16 * H, 0.04 * H) for sx in (-1, 1)]


def press(display: str, box) -> None:
    x, y = on_screen(0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3]))
    xdotool(display, "mousemove", str(x), str(y), "click", "1")


def draw_stroke(display: str, points: np.ndarray) -> None:
    """The finger down at the first point, along the rest, up at the last: one xdotool call."""
    x, y = on_screen(*points[0])
    args = ["mousemove", str(x), str(y), "mousedown", "1"]
    for p in points[1:]:
        x, y = on_screen(*p)
        args += ["sleep", "0.02", "mousemove", str(x), str(y)]
    xdotool(display, *args, "sleep", "0.05", "mouseup", "1")


def region(img: np.ndarray, box) -> np.ndarray:
    """The part of a screenshot a frame-pixel box (x0, y0, x1, y1) is shown on."""
    x0, y0 = on_screen(*box[:2])
    x1, y1 = on_screen(*box[2:])
    return img[y0:y1, x0:x1]


def button_wrong(img: np.ndarray, st: DrawingStation) -> str:
    """"" when the attract screen shows the drawing button (paper in an orange frame), else what
    is missing."""
    button = region(img, st.invite_box)
    paper, frame = near(button, (255, 252, 240), 12).mean(), near(button, PART_COLOURS[0], 40).sum()
    return "" if paper > 0.3 and frame > 50 else f"no drawing button: paper {paper:.2f}, frame {frame} px"


def drawing_wrong(img: np.ndarray, st: DrawingStation) -> str:
    """"" when the paper shows the body in the middle and an arm either side, each in the colour
    the creature will have, else what is missing."""
    paper = region(img, st.canvas)
    third, half = paper.shape[1] // 3, paper.shape[1] // 2
    if near(paper, (255, 252, 240), 12).mean() <= 0.4:
        return "no paper"
    for what, colour, where in (("body", PART_COLOURS[0], slice(third, 2 * third)),
                                ("left arm", PART_COLOURS[1], slice(0, half)),
                                ("right arm", PART_COLOURS[2], slice(half, None))):
        here = near(paper[:, where], colour, 40).sum()
        if here <= 150 or here <= 4 * (near(paper, colour, 40).sum() - here):
            return f"the {what}: {here} px where it was drawn, {near(paper, colour, 40).sum() - here} elsewhere"
    return ""


def drawing(http: int) -> dict:
    return (status(http) or {}).get("drawing") or {}


def test_a_child_draws_a_creature_on_the_kiosk_screen_then_drives_it_with_their_body(xvfb, tmp_path):
    if shutil.which("xdotool") is None:
        pytest.fail("xdotool is not installed: `bash setup.sh --test` installs it")
    udp, http, aud = free_port(socket.SOCK_DGRAM), free_port(), free_port()
    cfg = window_kiosk_config(tmp_path, udp, http, aud, size=(W, H), extra="[draw]\nenabled = true\n")
    kiosk = start_window_kiosk(cfg, xvfb, tmp_path / "kiosk.stderr")
    peer = None
    watcher = Watcher(f"ws://127.0.0.1:{aud}/ws")
    st = DrawingStation(W, H)  # the same layout the kiosk draws: where its buttons and paper are
    shots = {}

    def alive() -> None:
        assert kiosk.poll() is None, (tmp_path / "kiosk.stderr").read_text()[-3000:]

    try:
        assert wait_until(lambda: (status(http) or {}).get("screen") == "attract" or kiosk.poll() is not None,
                          timeout=180, step=0.3), "the kiosk did not come up"
        alive()
        assert status(http)["backend"] == "window"

        def shows(name: str, wrong) -> bool:
            shots[name] = screenshot(xvfb)
            return not wrong(shots[name], st)
        assert wait_until(lambda: shows("attract", button_wrong), timeout=30, step=0.2), \
            button_wrong(shots["attract"], st)
        # No pointer on a kiosk while the mouse is still (the window appearing under it may
        # count as a move, which shows it for a moment).
        assert wait_until(lambda: (status(http) or {}).get("pointer_visible") is False, timeout=60, step=0.2)
        # The child touches the button in the corner: the drawing screen.
        press(xvfb, st.invite_box)
        assert wait_until(lambda: (status(http) or {}).get("screen") == "drawing" or kiosk.poll() is not None,
                          timeout=30, step=0.2), f"the button did not open the drawing screen: {status(http)}"
        alive()
        assert wait_until(lambda: (status(http) or {}).get("pointer_visible"), timeout=30, step=0.2), \
            "a mouse moved on a kiosk that takes pointer input, and its pointer stayed hidden"
        strokes = creature_strokes(st)
        for i, points in enumerate(strokes):
            draw_stroke(xvfb, points)
            assert wait_until(lambda: drawing(http).get("strokes", 0) > i or kiosk.poll() is not None,
                              timeout=30, step=0.2), f"stroke {i + 1} not taken: {drawing(http)}"
            alive()
        assert drawing(http)["refused"] == 0
        assert wait_until(lambda: shows("drawing", drawing_wrong), timeout=30, step=0.2), \
            drawing_wrong(shots["drawing"], st)
        press(xvfb, st.done_box)
        assert wait_until(lambda: drawing(http).get("made") == 1 or kiosk.poll() is not None, timeout=60,
                          step=0.3), f"the drawing did not become a creature: {drawing(http)}"
        alive()
        s = status(http)
        assert not s["drawing"]["open"] and s["screen"] in ("attract", "waiting")
        assert wait_until(lambda: (status(http) or {}).get("pointer_visible") is False, timeout=60, step=0.2), \
            "the pointer stayed up with the mouse still"
        assert [c["name"] for c in s["creatures"]] == ["squid", "drawn-1"]
        # The child who drew it steps up: arms out, held, then swung.
        peer = subprocess.Popen([sys.executable, str(PEER), str(udp), "drawn"])
        watcher.start()
        assert wait_until(lambda: [p["state"] for p in (status(http) or {}).get("performers", [])] == ["performing"]
                          or kiosk.poll() is not None, timeout=60, step=0.2), f"never chosen: {status(http)}"
        alive()
        chosen = time.monotonic()
        performer = status(http)["performers"][0]
        assert performer["creature"] == "drawn-1"
        # Nine seconds of kiosk time after the choice (the rest of the hold, then the arms
        # swinging for at least five), however long the machine takes.
        assert wait_until(lambda: len(a := watcher.since(chosen)) > 1 and a[-1][1] - a[0][1] > 9.0
                          or watcher.error is not None or kiosk.poll() is not None, timeout=120, step=0.2), \
            watcher.error
        assert watcher.error is None, watcher.error
        alive()
        shots["performing"] = screenshot(xvfb)
        xdotool(xvfb, "key", "ctrl+shift+q")
        assert kiosk.wait(30) == 0
    finally:
        watcher.stop_evt.set()
        for p in (peer, kiosk):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGKILL)
                p.wait()
        kiosk.log.close()
        for name, img in shots.items():
            Image.fromarray(img).save(tmp_path / f"screen-{name}.png")

    assert near(shots["performing"][TOP:TOP + 450], (255, 252, 240), 12).mean() < 0.2  # back to the creatures

    state = tmp_path / "state"
    events = [json.loads(line) for line in (state / "kiosk-state.jsonl").read_text().splitlines()]
    kinds = [e["event"] for e in events]
    assert kinds.index("drawing") < kinds.index("drawn") < kinds.index("select"), kinds
    drawn = next(e for e in events if e["event"] == "drawn")
    assert drawn["creature"] == "drawn-1" and drawn["parts"] == 3
    # The creature is built: one mesh (the arms merged onto the body), its three parts rigged.
    saved = sorted((state / "drawn").glob("*-1.animesh"))
    assert len(saved) == 1
    made = Session()
    assert made.execute("load", {"target": str(saved[0])})["ok"]
    names = list(made.character.skeleton.names)
    assert len(made.character.shapes()) == 1 and len(names) == drawn["joints"]
    assert {n.split("_")[0] for n in names} >= {"part1", "part2"}
    sel = next(e for e in events if e["event"] == "select")
    # Arms out: the two arms drawn.
    assert sel["creature"] == "drawn-1" and {n.split("_")[0] for n in sel["part"]} == {"part1", "part2"}, sel
    # Those arms move with the child; the body they hang from stays where it is.
    frames = [f for f in watcher.since(chosen) if f[2].shape[0] == len(names)]
    assert len(frames) > 30, f"{len(frames)} frames of the drawn creature"
    pos = np.stack([f[2] for f in frames])                                    # (F, J, 3)
    travel = np.linalg.norm(pos - pos.mean(axis=0), axis=2).max(axis=0)       # (J,) furthest from its mean
    arms = [j for j, n in enumerate(names) if n.split("_")[0] in ("part1", "part2")]
    body = [j for j, n in enumerate(names) if n.split("_")[0] not in ("part1", "part2")]
    print(f"\ndrawn creature: {len(names)} joints; arm joints travel up to {travel[arms].max():.3f}, "
          f"the rest up to {travel[body].max() if body else 0.0:.3f} (creature units), {len(frames)} frames")
    assert travel[arms].max() > 0.05, travel
    assert travel[arms].max() > 3 * travel[body].max() if body else True, (travel, names)
    assert "Traceback" not in (tmp_path / "kiosk.stderr").read_text()
