"""The kiosk soak: hours of simulated visitors at accelerated time.

The kiosk as it runs in a museum — its creature sessions, the OSCeleton bridge's decoder (fed
datagrams, no socket), the director, the logs — with a day of visitors from
:func:`app.kiosk.visitors.plan_visits`: children alone and in pairs, poses, the cycle gesture,
occlusion dropouts, NaN floods, and the bridge stopping and starting again. A frame is drawn
(headless) once a simulated minute, so the renderer and the pictures run too.

Figures: restarts needed (frames that failed, frames slower than the watchdog's limit: each
would have restarted a real kiosk), RSS at the start (after a simulated minute) and its growth,
each log's size against its bound, visits started and visits that came back to attract mode,
the screens shown, the accelerated frame time. The soak asks, for 2 hours: zero restarts,
RSS growth < 50 MB, logs within their bound, every visit back to attract.

    python -m animesh.benchmarks.bench_kiosk --hours 2          # the figure for the closing note
    python -m animesh.benchmarks.bench_kiosk --hours 2 --record  # the same with takes kept
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np

from animesh.app.kiosk.config import config_from_dict
from animesh.app.kiosk.kiosk import Kiosk
from animesh.app.kiosk.visitors import plan_visits

WARM_S = 60.0      # simulated seconds before the first RSS reading
DRAW_EVERY = 60.0  # simulated seconds between drawn frames
TAIL_S = 20.0      # after the last visit: long enough for everyone to leave and attract to come back


def rss_mb() -> float:
    """Resident set size of this process (MB), from /proc/self/statm."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def soak(seconds: float, seed: int = 12, record: bool = False, state_dir: str | None = None,
         max_bytes: int = 1_000_000, draw: bool = True, outage_every: float = 1200.0, gap=(6.0, 30.0)) -> dict:
    """Run the kiosk for ``seconds`` of simulated visitors (then TAIL_S of nobody); the figures.
    ``outage_every``: about one bridge outage per this many seconds; ``gap``: attract-mode
    seconds between visits (min, max)."""
    own = None
    if state_dir is None:
        own = tempfile.TemporaryDirectory(prefix="animesh-kiosk-soak-")
        state_dir = own.name
    cfg = config_from_dict({"kiosk": {"state_dir": state_dir, "record": record, "keep_takes": 5},
                            "status": {"listen": ""}, "log": {"max_bytes": max_bytes, "backups": 3},
                            "screen": {"width": 480, "height": 270}})
    plan = plan_visits(seconds, seed=seed, gesture=cfg.kiosk.cycle_gesture, outage_every=outage_every, gap=gap)
    kiosk = Kiosk(cfg, plan=plan, window=False, draw=draw, status=False, watchdog=False, stderr=False, lazy=True)
    rss: list[tuple[float, float]] = []
    marks = {"start": None}
    next_draw = [kiosk.now]  # the first frame is drawn before the first RSS reading (GL set-up)
    next_rss = [kiosk.now + WARM_S]

    def on_frame(k) -> None:
        if k.now >= next_rss[0]:
            rss.append((round(k.now, 1), round(rss_mb(), 1)))
            if marks["start"] is None:
                marks["start"] = rss[-1][1]
            next_rss[0] += 600.0
        if k.now >= next_draw[0]:
            k.draw_next()
            next_draw[0] += DRAW_EVERY

    try:
        figures = kiosk.run_simulated(seconds + TAIL_S, on_frame=on_frame)
        d = kiosk.director
        end_rss = rss_mb()
        fs = np.asarray(kiosk.frame_seconds, np.float64) * 1e3
        sizes = kiosk.logs.sizes()
        bound = kiosk.logs.bound()
        takes = sum(len(st.session.character.takes) - st.session.own_takes for st in kiosk.stages)
        out = {"kiosk_soak_simulated_s": figures["kiosk_seconds"], "kiosk_soak_wall_s": figures["wall_seconds"],
               "kiosk_soak_speedup": round(figures["kiosk_seconds"] / max(figures["wall_seconds"], 1e-9), 1),
               "kiosk_soak_restarts_needed": figures["frame_errors"] + figures["slow_frames"],
               "kiosk_soak_frame_errors": figures["frame_errors"], "kiosk_soak_slow_frames": figures["slow_frames"],
               "kiosk_soak_rss_start_mb": marks["start"], "kiosk_soak_rss_end_mb": round(end_rss, 1),
               "kiosk_soak_rss_growth_mb": round(end_rss - (marks["start"] or end_rss), 1),
               "kiosk_soak_rss_every_10min_mb": [m for _, m in rss],
               "kiosk_soak_log_bytes": sizes, "kiosk_soak_log_bound_bytes": bound,
               "kiosk_soak_logs_within_bound": all(v <= bound for v in sizes.values()),
               "kiosk_soak_visits_started": d.visits + (1 if d.visit_open else 0),
               "kiosk_soak_visits_back_to_attract": d.visits, "kiosk_soak_visit_open_at_end": d.visit_open,
               "kiosk_soak_visitors_planned": len(plan.visitors), "kiosk_soak_visitors_performed": d.visitors,
               "kiosk_soak_outages_planned": len(plan.outages), "kiosk_soak_screens": dict(d.screens),
               "kiosk_soak_final_screen": d.screen, "kiosk_soak_command_errors": d.errors,
               "kiosk_soak_visitor_takes_kept": takes, "kiosk_soak_record": record,
               "kiosk_soak_frame_ms_p50": round(float(np.median(fs)), 3) if fs.size else None,
               "kiosk_soak_frame_ms_p99": round(float(np.percentile(fs, 99)), 3) if fs.size else None}
    finally:
        kiosk.close("soak done", 0)
        if own is not None:
            own.cleanup()
    return out


def run(quick: bool = False) -> dict:
    """2 simulated minutes with ``quick`` (what CI runs as a test), else 20; the 2-hour figure
    is the command in the module docstring."""
    t0 = time.perf_counter()
    out = soak(120.0, outage_every=60.0, gap=(4.0, 12.0)) if quick else soak(1200.0)
    out["kiosk_soak_bench_s"] = round(time.perf_counter() - t0, 1)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m animesh.benchmarks.bench_kiosk", description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=12)
    ap.add_argument("--record", action="store_true", help="keep takes (record = true, keep_takes = 5)")
    args = ap.parse_args()
    print(json.dumps(soak(args.hours * 3600.0, seed=args.seed, record=args.record)))


if __name__ == "__main__":
    main()
