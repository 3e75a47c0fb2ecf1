"""The audience view's cost to the engine and its latency, measured in one run:

* the engine's tick (step + the audience publish, paced by the wall clock as a realtime session
  runs) with no viewer, then with 50 WebSocket viewers on loopback (in another process, as
  browsers would be): p50, p99, the 2 ms budget, the ratio;
* frames and frame bytes each viewer received per second, frames the server skipped;
* tick → drawn frame in a headless Chromium (the page's own timestamps), p50 and p95, when
  Debian's chromium and Playwright are installed;
* the load average (the machine may be shared)."""
from __future__ import annotations

import json
import os
import time

import numpy as np

from animesh.benchmarks.audience_rig import LiveRig, chromium_path, launch_chromium, squid_session, viewers_process

BUDGET_MS = 2.0


def _ticks(rig: LiveRig, seconds: float) -> tuple[np.ndarray, float]:
    """The ticks' times (ms) over ``seconds``, and this process's CPU seconds per second meanwhile
    (engine + audience server: what the viewers cost the process besides the tick)."""
    n0 = len(rig.tick_seconds)
    c0, w0 = time.process_time(), time.monotonic()
    time.sleep(seconds)
    cpu = (time.process_time() - c0) / (time.monotonic() - w0)
    return np.asarray(rig.tick_seconds[n0:], np.float64) * 1e3, round(cpu, 3)


def _stats(ms: np.ndarray) -> dict:
    return {"n": int(ms.size), "p50_ms": round(float(np.percentile(ms, 50)), 4),
            "p99_ms": round(float(np.percentile(ms, 99)), 4), "max_ms": round(float(ms.max()), 4),
            "over_budget": int(np.sum(ms > BUDGET_MS))}


def _latency(url: str, seconds: float) -> dict:
    if chromium_path() is None:
        return {"skipped": "no chromium (apt-get install chromium)"}
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return {"skipped": "no playwright (pip install playwright)"}
    with sync_playwright() as p:
        browser = launch_chromium(p)
        try:
            page = browser.new_page(viewport={"width": 480, "height": 360})
            page.goto(url)
            page.wait_for_function("window.__audience && window.__audience.drawn > 10", timeout=120_000)
            page.evaluate("window.__audience.latencies.length = 0")
            time.sleep(seconds)
            lat = np.asarray(page.evaluate("window.__audience.latencies"), np.float64)
        finally:
            browser.close()
    if lat.size == 0:
        return {"n": 0}
    return {"n": int(lat.size), "p50_ms": round(float(np.percentile(lat, 50)), 2),
            "p95_ms": round(float(np.percentile(lat, 95)), 2), "max_ms": round(float(lat.max()), 2)}


def run(quick: bool = False) -> dict:
    seconds = 3.0 if quick else 10.0
    viewers = 50
    rig = LiveRig(squid_session(24000)).start()
    try:
        time.sleep(1.0)  # first ticks: caches warm
        alone, cpu_alone = _ticks(rig, seconds)
        swarm = viewers_process(rig.url, viewers, seconds + 3.0)
        until = time.monotonic() + 60.0
        while rig.audience.stats()["clients"] < viewers and time.monotonic() < until and swarm.poll() is None:
            time.sleep(0.05)  # the viewers' process starts and connects
        time.sleep(1.0)  # they receive the character
        stats0 = rig.audience.stats()
        crowd, cpu_crowd = _ticks(rig, seconds)
        stats1 = rig.audience.stats()
        out, _ = swarm.communicate(timeout=120)
        got = json.loads(out.strip().splitlines()[-1]) if out.strip() else []
        latency = _latency(rig.url, seconds)
    finally:
        rig.stop()
    a, c = _stats(alone), _stats(crowd)
    frames = [g["frames"] / (seconds + 3.0) for g in got]
    errors = [g["error"] for g in got if "error" in g]
    return {"audience": {
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "tick_no_viewers": a, f"tick_{viewers}_viewers": c,
        "tick_p99_ratio": round(c["p99_ms"] / a["p99_ms"], 3) if a["p99_ms"] > 0 else None,
        "budget_ms": BUDGET_MS, "process_cpu_per_s_no_viewers": cpu_alone,
        f"process_cpu_per_s_{viewers}_viewers": cpu_crowd,
        "viewers_connected": stats1["clients"], "viewer_errors": len(errors),
        "frame_bytes_per_client_per_s": stats1["frame_bytes_per_client_per_s"],
        "frames_per_viewer_per_s_median": round(float(np.median(frames)), 1) if frames else None,
        "frames_skipped_while_measured": stats1["frames_skipped"] - stats0["frames_skipped"],
        "latency_tick_to_browser_frame": latency}}
