"""``animesh devices [--json] [--units U]``: the device routes, what was found, and why a route is
unavailable; for the Kinect OSC routes, which units their numbers are read in."""
from __future__ import annotations

import json

from animesh.app import argtypes
from animesh.devices.body_units import UNITS, describe
from animesh.devices.routes import ROUTES, list_routes


def add_arguments(p) -> None:
    p.add_argument("--json", action="store_true", help="one JSON object: {\"routes\": [...]}")
    p.add_argument("--listen", default="127.0.0.1", type=argtypes.host(),
                   help="address the UDP listeners would bind (default 127.0.0.1)")
    p.add_argument("--units", choices=UNITS + ("auto",), default="auto",
                   help="the units the Kinect OSC routes would read (default auto: worked out from the first "
                        "frames); give them to a command as ROUTE?units=U or --units")


def run(args) -> int:
    routes = list_routes(listen=args.listen)
    for r in routes:
        if "units" in ROUTES[r["route"].split(":")[0]].options:
            r["units"] = args.units
    if args.json:
        print(json.dumps({"routes": routes}))
        return 0
    width = max(len(r["route"]) for r in routes)
    for r in routes:
        mark = "yes" if r["available"] else "no "
        units = ""
        if "units" in r:
            units = " [units: " + ("worked out from the first frames" if r["units"] == "auto"
                                   else describe(r["units"])) + "]"
        print(f"{r['route']:<{width}}  {mark}  {r['description']} — {r['reason']}{units}")
    return 0
