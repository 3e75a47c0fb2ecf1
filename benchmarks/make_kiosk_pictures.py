"""The kiosk pictures (docs/kiosk.md): each screen of ``animesh kiosk`` as it shows it, from
simulated children on the built-in squid — attract, choosing (the dwell ring filling, the
"Freeze!" cue), performing, together, too far mid-play (the hint at the edge), come closer (a NaN flood from the bridge), taking a nap (the bridge
stopped under a child) — written as ``docs/img/kiosk-SCREEN.png`` and a contact sheet
``docs/img/kiosk.png``. The frames are the kiosk's own (headless: EGL, or the software
rasterizer without one), the same a screen would show.

    python -m animesh.benchmarks.make_kiosk_pictures [--out docs/img] [--size 640x360]
"""
from __future__ import annotations

import argparse
import os
import tempfile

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
SCREEN_OF = {"far": "performing"}
ORDER = ["attract", "choosing", "performing", "together", "far", "come_closer", "nap"]


def _shoot(plan: VisitPlan, shots: dict, width: int, height: int, state_dir: str) -> dict:
    cfg = config_from_dict({"kiosk": {"state_dir": state_dir}, "status": {"listen": ""},
                            "screen": {"width": width, "height": height}})
    k = Kiosk(cfg, plan=plan, window=False, status=False, watchdog=False, stderr=False, lazy=True)
    got: dict = {}
    due = sorted(shots.items(), key=lambda kv: kv[1])

    def on_frame(kiosk) -> None:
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


def make(out: str, width: int = 640, height: int = 360) -> list[str]:
    with tempfile.TemporaryDirectory(prefix="animesh-kiosk-pictures-") as tmp:
        frames = _shoot(VisitPlan(PLAY, [], 60.0), SHOTS, width, height, os.path.join(tmp, "a"))
        frames.update(_shoot(VisitPlan(FAULTS, [OUTAGE], 60.0), FAULT_SHOTS, width, height, os.path.join(tmp, "b")))
        frames.update(_shoot(VisitPlan(FAR, [], 60.0), FAR_SHOTS, width, height, os.path.join(tmp, "c")))
    os.makedirs(out, exist_ok=True)
    paths = [str(write_png(os.path.join(out, f"kiosk-{name.replace('_', '-')}.png"), frames[name])) for name in ORDER]
    small = [f[::2, ::2] for f in (frames[n] for n in ORDER if n != "far")]
    paths.append(str(write_png(os.path.join(out, "kiosk.png"), contact_sheet(small, cols=3))))
    return paths


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m animesh.benchmarks.make_kiosk_pictures",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/img")
    ap.add_argument("--size", default="640x360")
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.lower().split("x"))
    for p in make(args.out, w, h):
        print(p)


if __name__ == "__main__":
    main()
