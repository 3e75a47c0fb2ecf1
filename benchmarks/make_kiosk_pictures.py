"""The kiosk pictures (docs/kiosk.md): each screen of ``animesh kiosk`` as it shows it, from
simulated children on the built-in squid — attract, choosing (the dwell ring filling, the
"Freeze!" cue), performing, together, too far mid-play (the hint at the edge), come closer (a NaN flood from the bridge), taking a nap (the bridge
stopped under a child), the drawing station (a body and an arm drawn, the other arm under the
finger) and the creature drawn there, its arms driven by the child who drew it — written as
``docs/img/kiosk-SCREEN.png`` and a contact sheet ``docs/img/kiosk.png``. The frames are the kiosk's own (headless: EGL, or the software
rasterizer without one), the same a screen would show.

    python -m animesh.benchmarks.make_kiosk_pictures [--out docs/img] [--size 640x360] [--only NAME ...]
"""
from __future__ import annotations

import argparse
import os
import tempfile

import numpy as np

from animesh.app.gif import contact_sheet, write_png
from animesh.app.kiosk.config import config_from_dict
from animesh.app.kiosk.kiosk import Kiosk
from animesh.app.kiosk.visitors import Move, Outage, Visitor, VisitPlan

# Kiosk seconds (the kiosk opens at about 4.4 s, when the squid's attract take is made).
PLAY = [Visitor(1, 8.0, [Move("enter", 1.5), Move("hold", 0.6), Move("hold", 2.6, pose="wide"),
                         Move("play", 14.0, pose="wide"), Move("leave", 1.5)], x=-0.45, side=-1.0, seed=11),
        Visitor(2, 16.0, [Move("enter", 1.5), Move("hold", 2.6, pose="down"), Move("play", 10.0, pose="down"),
                          Move("leave", 1.5)], x=0.45, seed=12)]
SHOTS = {"attract": 7.0, "choosing": 11.0, "performing": 14.5, "together": 22.5}
# Still choosing (arms swinging) when the bridge's frames turn to NaN: nobody performs a part
# yet, so the whole screen asks to come closer.
FAULTS = [Visitor(3, 6.0, [Move("enter", 1.5), Move("play", 3.0, pose="wide"), Move("nan", 3.0),
                           Move("hold", 30.0, pose="wide")], seed=13)]
OUTAGE = Outage(16.0, 20.0)
FAULT_SHOTS = {"come_closer": 12.5, "nap": 21.0}
# A child who plays, then steps back past the Kinect's 4 m: the creature stays, a hint shows.
FAR = [Visitor(4, 8.0, [Move("enter", 1.5), Move("hold", 0.6), Move("hold", 2.6, pose="wide"),
                        Move("play", 2.0, pose="wide"), Move("step", 0.8, dz=2.2), Move("play", 8.0, pose="wide")],
               x=-0.3, side=-1.0, seed=14, sway=0.03)]
FAR_SHOTS = {"far": 17.5}
# The drawing station ([draw] enabled): a child touches the button at 5 s, draws a body and
# an arm, and is drawing the other arm when the picture is taken; then lifts the finger, presses
# the tick, steps up, arms out, and plays with what they drew.
DRAWER = [Visitor(5, 9.0, [Move("enter", 1.5), Move("hold", 0.6), Move("hold", 2.6, pose="wide"),
                           Move("play", 12.0, pose="wide")], x=0.1, seed=15, sway=0.02)]
DRAW_SHOTS = {"drawing": 7.0, "drawn": 16.5}
SCREEN_OF = {"far": "performing", "drawn": "performing"}
ORDER = ["attract", "choosing", "performing", "together", "far", "come_closer", "nap", "drawing", "drawn"]


def _outline(cx: float, cy: float, rx: float, ry: float, n: int = 48) -> np.ndarray:
    """(n + 1, 2) float64: a closed round stroke, frame pixels."""
    a = np.linspace(0.0, 2 * np.pi, n + 1)
    return np.stack([cx + rx * np.cos(a), cy + ry * np.sin(a)], axis=1)


def _drag(points: np.ndarray, lift: bool = True) -> list:
    return ([("press", *points[0])] + [("drag", *p) for p in points[1:]]
            + ([("release", *points[-1])] if lift else []))


def _drawing_child():
    """An on_frame for the drawing station: the child's touches, each at its kiosk time."""
    done: set[str] = set()

    def touch(kiosk) -> None:
        st = kiosk.drawn.station
        c, h = st.canvas, st.h
        cx, cy = 0.5 * (c[0] + c[2]), 0.5 * (c[1] + c[3])
        body = _outline(cx, cy + 0.02 * h, 0.16 * h, 0.14 * h)
        arms = [_outline(cx + sx * 0.3 * h, cy - 0.03 * h, 0.16 * h, 0.045 * h) for sx in (-1, 1)]
        steps = [(5.0, "open", [("press", *_middle(st.invite_box))]),
                 (5.6, "body", _drag(body)), (6.2, "arm", _drag(arms[0])),
                 (6.6, "half", _drag(arms[1][:30], lift=False)),
                 (7.4, "lift", [("drag", *p) for p in arms[1][30:]] + [("release", *arms[1][-1])]),
                 (7.8, "tick", [("press", *_middle(st.done_box))])]
        for at, name, events in steps:
            if kiosk.now >= at and name not in done:
                done.add(name)
                kiosk.drawn.pointer(events, kiosk.now)
    return touch


def _middle(box) -> tuple[float, float]:
    return 0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])


def _shoot(plan: VisitPlan, shots: dict, width: int, height: int, state_dir: str, draw: bool = False) -> dict:
    cfg = config_from_dict({"kiosk": {"state_dir": state_dir}, "status": {"listen": ""},
                            "screen": {"width": width, "height": height}, "draw": {"enabled": draw}})
    k = Kiosk(cfg, plan=plan, window=False, status=False, watchdog=False, stderr=False, lazy=True)
    got: dict = {}
    due = sorted(shots.items(), key=lambda kv: kv[1])

    child = _drawing_child() if draw else None

    def on_frame(kiosk) -> None:
        if child is not None:
            child(kiosk)
        if due and kiosk.now + 1.0 / cfg.screen.fps >= due[0][1]:
            kiosk.draw_next()  # the next frame is the picture
        if due and kiosk.now >= due[0][1] and kiosk.display.frame is not None:
            name, _ = due.pop(0)
            if kiosk.director.screen != SCREEN_OF.get(name, name):
                raise RuntimeError(f"at {kiosk.now:.1f} s the screen is {kiosk.director.screen}, not {name}")
            got[name] = kiosk.display.frame.copy()
    try:
        k.run_simulated(max(shots.values()) + 0.5 - k.now, on_frame=on_frame)
    finally:
        k.close()
    return got


# Each run of the kiosk: its visitors, outages, the pictures it gives, whether [draw] is on.
RUNS = [(PLAY, [], SHOTS, False), (FAULTS, [OUTAGE], FAULT_SHOTS, False), (FAR, [], FAR_SHOTS, False),
        (DRAWER, [], DRAW_SHOTS, True)]


def make(out: str, width: int = 640, height: int = 360, only: list[str] | None = None) -> list[str]:
    """Write the pictures (``only``: just these, and no contact sheet); returns their paths."""
    names = [n for n in ORDER if only is None or n in only]
    frames: dict = {}
    with tempfile.TemporaryDirectory(prefix="animesh-kiosk-pictures-") as tmp:
        for i, (visitors, outages, shots, draw) in enumerate(RUNS):
            if any(n in shots for n in names):
                frames.update(_shoot(VisitPlan(visitors, outages, 60.0), shots, width, height,
                                     os.path.join(tmp, str(i)), draw=draw))
    os.makedirs(out, exist_ok=True)
    paths = [str(write_png(os.path.join(out, f"kiosk-{name.replace('_', '-')}.png"), frames[name])) for name in names]
    if only is None:
        small = [f[::2, ::2] for f in (frames[n] for n in ORDER if n not in ("far", "drawing", "drawn"))]
        paths.append(str(write_png(os.path.join(out, "kiosk.png"), contact_sheet(small, cols=3))))
    return paths


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m animesh.benchmarks.make_kiosk_pictures",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/img")
    ap.add_argument("--size", default="640x360")
    ap.add_argument("--only", nargs="+", choices=ORDER, help="just these pictures (no contact sheet)")
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.lower().split("x"))
    for p in make(args.out, w, h, args.only):
        print(p)


if __name__ == "__main__":
    main()
