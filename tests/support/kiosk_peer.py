"""A Kinect bridge for the kiosk's loopback tests: OSCeleton's messages (``/joint`` name, user,
x, y, z, confidence, one message per joint; ``/new_user``, ``/lost_user``) sent with python-osc
at 30 frames a second in real time, for the children of a scenario.

    python tests/support/kiosk_peer.py PORT SCENARIO [--from SECONDS] [--users-from N]
    python tests/support/kiosk_peer.py PORT arrival --child I

``--from`` starts the scenario that many seconds in (a bridge restarted mid-visit); user ids
start at ``--users-from`` (OSCeleton hands out new ids after a restart). Run as a process so a
test can kill it like a bridge that dies.

``arrival``: one of the ten restless children of :func:`arrivals` (user id ``I`` + 1) walks in
as the peer starts and goes on with their stream until the peer gets SIGUSR1; then they walk
out, the bridge says /lost_user and the peer exits.
"""
from __future__ import annotations

import argparse
import math
import signal
import time

import numpy as np

from pythonosc.udp_client import SimpleUDPClient

from animesh.app.kiosk.visitors import FRAME_RATE, Move, Visitor, arrival_at, restless_child

# Seconds from the start of the scenario. "screens": attract, one child (choosing, then
# performing, half hidden for a second, then a step back past the sensor's range for 3 s: a
# hint at the edge, the creature stays), a second (together), both leave (attract again), a
# third child whose frames go NaN for a while before they are chosen (come closer) and who
# stays in the middle of the view (for the bridge to be killed under them: nap). "drawn": the
# child who has just drawn a creature steps up, holds arms out (the two arms drawn) for 5 s,
# then swings them.
SCENARIOS = {
    "screens": [
        Visitor(1, 3.0, [Move("enter", 1.5), Move("play", 4.0, pose="wide"), Move("hold", 3.0, pose="wide"),
                         Move("play", 4.0, pose="wide"),
                         Move("occlude", 1.0, pose="wide", hidden=("l_hand", "l_elbow", "r_knee", "r_foot")),
                         Move("play", 1.0, pose="wide"), Move("step", 0.8, dz=2.2), Move("play", 3.4, pose="wide"),
                         Move("step", 0.8, dz=-2.2), Move("play", 1.0, pose="wide"), Move("leave", 1.5)],
                x=-0.5, seed=1),
        Visitor(2, 13.0, [Move("enter", 1.5), Move("play", 2.0, pose="down"), Move("hold", 3.0, pose="down"),
                          Move("play", 6.5, pose="down"), Move("leave", 1.5)], x=0.5, side=1.0, seed=2),
        Visitor(3, 35.0, [Move("enter", 1.5), Move("play", 1.0, pose="wide"), Move("nan", 4.0),
                          Move("hold", 300.0, pose="wide")], x=0.0, seed=3),
    ],
    "drawn": [
        Visitor(1, 0.5, [Move("enter", 1.5), Move("hold", 5.0, pose="wide"), Move("play", 300.0, pose="wide")],
                x=0.0, seed=4, sway=0.02),
    ],
}


def arrivals(arrive: float = 6.0) -> list[Visitor]:
    """Ten children walking in at ``arrive`` (6 s: when ``test_kiosk_arrivals`` has them walk
    in; a child's sway and jitter follow the scenario's clock): the restless child's stream
    (seed 7) cut at ten random rows (seed 1), the arrivals that test runs headless; user ids 1–10."""
    moves = restless_child(7)
    rows = np.random.default_rng(1).integers(0, 500 * 30, 10)
    return [arrival_at(moves, int(row), arrive=arrive, user=i + 1, seed=i) for i, row in enumerate(rows)]


def walking_out(v: Visitor, t: float) -> Visitor:
    """``v`` walking out from where they stand at ``t`` (1.5 s), the bridge saying goodbye after."""
    return Visitor(v.user, t, [Move("leave", 1.5)], x=v._x_at(t), z=v._z_at(t), height=v.height, side=v.side,
                   seed=v.seed)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("port", type=int)
    ap.add_argument("scenario", choices=sorted([*SCENARIOS, "arrival"]))
    ap.add_argument("--child", type=int, default=0, help="arrival: which of the ten children")
    ap.add_argument("--from", dest="start", type=float, default=0.0)
    ap.add_argument("--users-from", type=int, default=0)
    args = ap.parse_args(argv)
    client = SimpleUDPClient("127.0.0.1", args.port)
    leave = []
    if args.scenario == "arrival":
        visitors = [arrivals()[args.child]]
        args.start = visitors[0].arrive  # the child walks in as the peer starts
        signal.signal(signal.SIGUSR1, lambda *_: leave.append(True))
    else:
        visitors = SCENARIOS[args.scenario]
    t0 = time.monotonic() - args.start
    said_hello, said_goodbye = set(), set()
    frame = int(args.start * FRAME_RATE)
    while True:
        frame += 1
        t = frame / FRAME_RATE
        wait = t0 + t - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        if leave and visitors[0].moves[0].kind != "leave":
            visitors = [walking_out(visitors[0], t)]
        if leave and said_goodbye:
            return
        for v in visitors:
            uid = v.user + args.users_from
            joints = v.joints(t)
            if joints is None:
                if v.goodbye and t >= v.leave + 1.0 and uid not in said_goodbye and uid in said_hello:
                    client.send_message("/lost_user", uid)
                    said_goodbye.add(uid)
                continue
            if uid not in said_hello:
                client.send_message("/new_user", uid)
                said_hello.add(uid)
            for name, (x, y, z) in joints.items():
                xyz = [float("nan") if math.isnan(c) else float(c) for c in (x, y, z)]
                client.send_message("/joint", [name, uid, *xyz, 1.0])


if __name__ == "__main__":
    main()
