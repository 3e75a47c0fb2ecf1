"""The audience view's cost to the engine and its latency, measured in one run:

* the engine's tick (step + the audience publish, paced by the wall clock as a realtime session
  runs) with no viewer, then with 50 WebSocket viewers on loopback (in another process, as
  browsers would be): p50, p99, the 2 ms budget, the ratio; the CPU of the engine's process
  and of the audience server's own process;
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


def _cpu_seconds(pid: int | None) -> float:
    """User + system CPU seconds of process ``pid`` so far (Linux /proc; 0 elsewhere)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, TypeError):
        return 0.0


def _ticks(rig: LiveRig, seconds: float) -> tuple[np.ndarray, float, float]:
    """The ticks' times (ms) over ``seconds``, this process's CPU seconds per second meanwhile
    (the engine: what the viewers cost it besides the tick) and the audience server process's."""
    n0 = len(rig.tick_seconds)
    pid = getattr(rig.audience, "server_pid", None)  # None: a server in the engine's process
    c0, s0, w0 = time.process_time(), _cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)
    wall = time.monotonic() - w0
    cpu, server = (time.process_time() - c0) / wall, (_cpu_seconds(pid) - s0) / wall
    return np.asarray(rig.tick_seconds[n0:], np.float64) * 1e3, round(cpu, 3), round(server, 3)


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


def _crowd(rig: LiveRig, viewers: int, seconds: float, nice: int) -> dict:
    """The ticks while ``viewers`` WebSocket viewers (another process at priority ``nice``)
    watch; their frames, the server's figures, each process's CPU per second."""
    swarm = viewers_process(rig.url, viewers, seconds + 3.0, nice=nice)
    until = time.monotonic() + 60.0
    while rig.audience.stats()["clients"] < viewers and time.monotonic() < until and swarm.poll() is None:
        time.sleep(0.05)  # the viewers' process starts and connects
    time.sleep(1.0)  # they receive the character
    stats0, v0, w0 = rig.audience.stats(), _cpu_seconds(swarm.pid), time.monotonic()
    ticks, cpu, server = _ticks(rig, seconds)
    stats1 = rig.audience.stats()
    swarm_cpu = (_cpu_seconds(swarm.pid) - v0) / (time.monotonic() - w0)
    out, _ = swarm.communicate(timeout=120)
    got = json.loads(out.strip().splitlines()[-1]) if out.strip() else []
    until = time.monotonic() + 60.0
    while rig.audience.stats()["clients"] > 0 and time.monotonic() < until:
        time.sleep(0.05)  # they have all left
    frames = [g["frames"] / (seconds + 3.0) for g in got]
    return {"tick": _stats(ticks), "process_cpu_per_s": cpu, "server_process_cpu_per_s": server,
            "viewers_process_cpu_per_s": round(swarm_cpu, 3), "viewers_nice": nice,
            "viewers_connected": stats1["clients"], "viewer_errors": sum("error" in g for g in got),
            "frame_bytes_per_client_per_s": stats1["frame_bytes_per_client_per_s"],
            "frames_per_viewer_per_s_median": round(float(np.median(frames)), 1) if frames else None,
            "frames_skipped_while_measured": stats1["frames_skipped"] - stats0["frames_skipped"]}


def run(quick: bool = False) -> dict:
    seconds = 3.0 if quick else 10.0
    viewers = 50
    rig = LiveRig(squid_session(24000)).start()
    try:
        until = time.monotonic() + 120.0
        while len(rig.tick_seconds) < 240 and time.monotonic() < until and rig.error is None:
            time.sleep(0.05)  # the first ticks compile and warm the caches: not measured
        alone, cpu_alone, server_alone = _ticks(rig, seconds)
        crowd = _crowd(rig, viewers, seconds, nice=0)
        # the same viewers taking only the CPU the engine leaves (as browsers on phones do)
        crowd_niced = _crowd(rig, viewers, seconds, nice=19)
        latency = _latency(rig.url, seconds)
    finally:
        rig.stop()
    a = _stats(alone)

    def ratio(c: dict) -> float | None:
        return round(c["tick"]["p99_ms"] / a["p99_ms"], 3) if a["p99_ms"] > 0 else None

    return {"audience": {
        "load_average": [round(x, 2) for x in os.getloadavg()], "budget_ms": BUDGET_MS,
        "tick_no_viewers": a, "process_cpu_per_s_no_viewers": cpu_alone,
        "server_process_cpu_per_s_no_viewers": server_alone,
        f"{viewers}_viewers": crowd, "tick_p99_ratio": ratio(crowd),
        f"{viewers}_viewers_at_nice_19": crowd_niced, "tick_p99_ratio_viewers_at_nice_19": ratio(crowd_niced),
        "latency_tick_to_browser_frame": latency}}
