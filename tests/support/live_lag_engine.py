"""A live engine for the pause test: a Session with the squid, an OSCeleton route on loopback
bound to tentacle 0, ticked by the wall clock the way the kiosk and the studio tick (a long frame
skips engine time). Every frame appends one line to ``OUT``:
``monotonic engine_time tip_x tip_y tip_z dropped_time``; "ready" once bound.

Usage: python live_lag_engine.py PORT OUT
"""
from __future__ import annotations

import sys
import time

from animesh.app.session.core import Session

TENTACLE = ",".join(f"tentacle0_{k}" for k in range(12))
ARM = "ShoulderLeft,ElbowLeft,WristLeft,HandLeft"


def main(port: int, out: str) -> int:
    s = Session()
    with open(out, "w", buffering=1) as f:
        for do, args in (("load", {"target": "squid"}), ("source", {"device": "osceleton", "port": port}),
                         ("bind", {"pairs": [f"{ARM}={TENTACLE}"]})):
            e = s.execute(do, args)
            if not e["ok"]:
                print(e, file=sys.stderr)
                return 2
        tip = s.character.skeleton.index("tentacle0_11")
        joints = s.world.table("joints")
        rows = joints.rows(s.ce)
        f.write("ready\n")
        frame = getattr(s, "frame", None)  # the session's own pacing, where it has one
        last = time.monotonic()
        while True:
            now = time.monotonic()
            if frame is not None:
                frame(now - last)
            else:
                s.loop.frame(now - last, draw=False)
            last = now
            clock = s.world.resource("clock")
            p = joints.columns["world_pos"][rows][tip]
            f.write(f"{now:.6f} {clock.time:.6f} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} {clock.dropped_time:.6f}\n")
            time.sleep(max(1 / 60 - (time.monotonic() - now), 0.0))


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]), sys.argv[2]))
