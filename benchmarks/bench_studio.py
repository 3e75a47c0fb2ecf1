"""Studio figures: frame time with the panels open, the tick rate, and input to the first frame
that shows it.

Each run starts ``animesh studio squid --stream walk`` on a virtual X display (Xvfb, as the
tests do; software GL: llvmpipe here) with matching on (the pose ranked every tick, the
candidate highlighted, the performer inset drawn), no frame-rate cap, for a few seconds, at
1280×720 and 960×540 with the viewport's antialiasing as the studio picks it (none on a
software rasterizer), each with the full mesh (``--no-lod``) and then with the level of detail
(a decimated mesh when the squid is small on screen: systems.render.lod), and at 1280×720 with
4× MSAA for comparison. The load average is printed beside the figures (a shared machine). While it runs, real key
presses (xdotool: Space, play/pause) are sent; the studio notes when each arrived and when the
frame that handled it was flipped, and input → frame is flip time − send time (one monotonic
clock). ``window_up_s`` is launch to the window found with its first three frames drawn (every
run but the first is warm: numba's and the scene's caches filled). The tick rate is ticks simulated ÷ seconds (120 whatever the frame rate).

    python -m animesh.benchmarks.bench_studio            # or: animesh bench --only studio
"""
from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time

import numpy as np

from animesh.benchmarks.xdrive import StudioRun, start_xvfb, xdotool

SIZES = ("1280x720", "960x540")


def _one(display: str, size: str, msaa: str, seconds: float, presses: int, lod: bool = True) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        report = os.path.join(tmp, "bench.json")
        launched = time.monotonic()
        r = StudioRun(display, tmp, "squid", "--stream", "walk", "--msaa", msaa, "--no-autosave",
                      "--bench", "600", "--bench-out", report, *([] if lod else ["--no-lod"]), size=size, fps=0)
        window_up = time.monotonic() - launched  # launch → the window found, its first frames drawn
        try:
            r.key("m")
            s0 = r.wait(lambda s: s["matching"]["active"] and s["frame"] >= 30, 60, "matching")
            t0, tick0, f0 = time.monotonic(), s0["tick"], s0["frame"]
            sent = []
            for _ in range(presses):
                time.sleep(seconds / (presses + 1))
                sent.append(time.monotonic())
                xdotool(display, "key", "space")
            time.sleep(seconds / (presses + 1))
            s1 = r.status()
            wall = time.monotonic() - t0
            xdotool(display, "key", "ctrl+q")
            r.proc.wait(60)
        finally:
            r.close()
        with open(report) as f:
            rep = json.load(f)
    frames = rep["frame"]
    keys = [i for i in rep["inputs"] if i["kind"] == "key SPACE"]
    lat = []
    for t in sent:  # the first press the studio saw after each send
        after = [i for i in keys if i["received"] >= t - 1e-4]
        if after:
            lat.append(1e3 * (after[0]["shown"] - t))
    out = {"frame_p50_ms": frames.get("p50_ms"), "frame_p99_ms": frames.get("p99_ms"),
           "fps_p50": round(1e3 / frames["p50_ms"], 1) if frames.get("p50_ms") else None,
           "parts_p50_ms": {k: v.get("p50_ms") for k, v in rep["parts"].items()},
           "tick_rate_hz": round((s1["tick"] - tick0) / wall, 1) if s1 else None,
           "frames": (s1["frame"] - f0) if s1 else None, "viewport": rep["viewport"], "msaa": rep["msaa"],
           "renderer": rep["gl"].get("renderer"), "drawn_vertices": rep.get("drawn_vertices"),
           "window_up_s": round(window_up, 2)}
    if lat:
        out["input_to_frame_p50_ms"] = round(float(np.percentile(lat, 50)), 2)
        out["input_to_frame_p99_ms"] = round(float(np.percentile(lat, 99)), 2)
    return out


def run(quick: bool = False) -> dict:
    if shutil.which("Xvfb") is None or shutil.which("xdotool") is None:
        return {"studio": "skipped: needs Xvfb and xdotool (bash setup.sh --test)"}
    display, xvfb = start_xvfb("1400x900x24")
    try:
        seconds, presses = (4.0, 6) if quick else (10.0, 12)
        out = {"studio_load_average_1min_before": round(os.getloadavg()[0], 2)}
        for size in SIZES:
            # the full mesh and the level of detail side by side, one after the other
            for lod in (False, True):
                r = _one(display, size, "auto", seconds, presses, lod=lod)
                for k, v in r.items():
                    out[f"studio_{size}_{'lod' if lod else 'full'}_{k}"] = v
            full, lod_ = out[f"studio_{size}_full_frame_p50_ms"], out[f"studio_{size}_lod_frame_p50_ms"]
            if full and lod_:
                out[f"studio_{size}_lod_speedup"] = round(full / lod_, 2)
        r = _one(display, SIZES[0], "4", seconds, presses)
        out[f"studio_{SIZES[0]}_msaa4_frame_p50_ms"] = r["frame_p50_ms"]
        out[f"studio_{SIZES[0]}_msaa4_frame_p99_ms"] = r["frame_p99_ms"]
        out["studio_load_average_1min_after"] = round(os.getloadavg()[0], 2)
        return out
    finally:
        xvfb.terminate()
        xvfb.wait(10)


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv), indent=1))
