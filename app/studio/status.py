"""What the studio's window tells a test or a benchmark: the status file (what it shows; where
its widgets, the character's joints and the performer's are on screen, in window pixels from
the top left; the matching candidates; the takes; the last input and when it showed), and the
``--bench`` report."""
from __future__ import annotations

import os

import numpy as np


def frame_stats(frame_times: list[float]) -> dict:
    a = np.asarray(frame_times[-240:], np.float64) * 1e3
    if a.size == 0:
        return {}
    return {"p50": round(float(np.percentile(a, 50)), 2), "p99": round(float(np.percentile(a, 99)), 2)}


def window_status(win) -> dict:
    """What the window shows, as the status file has it (see the module docstring)."""
    st = win.studio
    ch = st.character
    vx, vy, vw, vh = win.layout.viewport
    cam = getattr(win, "cam", None)
    out = {"pid": os.getpid(), "frame": win.frames, "tick": st.session.next_tick, "time": round(st.session.time, 6),
           "title": st.title, "dirty": st.dirty, "message": st.message, "message_ok": st.message_ok,
           "window": list(win.window_size), "viewport": [vx, vy, vw, vh], "msaa": win.msaa,
           "render": [win.renderer.width, win.renderer.height], "gl": win.renderer.gl_info(),
           "tool": st.tool, "selected_joint": st.selected_joint, "selected_take": st.selected_take,
           "recording": st.session.recording, "count_in": st.count_in_left, "playing": st.timeline.playing,
           "playhead": st.playhead, "loop": st.timeline.loop,
           "loop_points": [round(v, 6) for v in st.loop_points()], "takes": [ln.to_json() for ln in st.lanes()],
           "lane_rects": win.lane_rects, "widgets": win.ui.rects,
           "dialog": win.dialog.kind if win.dialog else None,
           "dialog_error": win.dialog.error if win.dialog else None, "asking_close": win.asking_close,
           "source": st.source_status(), "entries": len(st.session.entries), "project": st.project_path,
           "internal_errors": st.internal_errors, "frame_ms": frame_stats(win.frame_times),
           "last_input": win.last_input,
           "bind_pairs": list(st.bind_pairs), "show_skeleton": st.show_skeleton, "root_motion": st.root_motion,
           "lod": {"on": win.lod, "drawn_vertices": win.drawn_vertices,
                   "full_vertices": int(ch.skin.vertex_count) if ch is not None and ch.skin is not None else 0},
           "timeline_view": {"zoom": round(win.timeline_zoom, 4), "from": round(win.timeline_from, 4),
                             "origin": round(win.timeline_map[0], 2), "px_per_s": round(win.timeline_map[1], 4),
                             "ruler_labels": getattr(win, "ruler_labels", []), "loop_marks": win.loop_marks},
           "count_in_box": [round(v, 1) for v in win.count_in_box] if st.count_in_left is not None
           and getattr(win, "count_in_box", None) else None,
           "history": [[label, done] for label, done in st.history()], "hidden": sorted(st.hidden),
           "tints": [[[ch.skeleton.names[j] for j in js], list(c)] for js, c in win.part_tints()] if ch else []}
    m = st.matching
    cands = st.candidates()
    out["matching"] = {"active": bool(m is not None and m.active), "cursor": m.cursor if m is not None else None,
                       "candidates": cands, "shown": win.shown_candidates or [], "frozen": st.shown.frozen,
                       "current": cands[m.cursor]["key"] if m is not None and m.active and m.cursor < len(cands)
                       else None}
    if cam is not None:
        out["camera"] = {"eye": cam.eye.tolist(), "target": cam.target.tolist(), "up": cam.up.tolist(),
                         "fov_deg": cam.fov_deg}
    if ch is not None and win.screen is not None:
        names = ch.skeleton.names
        hl = st.highlight()
        out["joints"] = list(names)
        out["parents"] = ch.skeleton.parent.tolist()
        out["shapes"] = [s[0] for s in ch.shapes()]
        out["joints_world"] = np.round(win.joints_world, 6).tolist()
        out["joints_screen"] = [[round(float(x + vx), 2), round(float(y + vy), 2)] if ok else None
                                for (x, y), ok in zip(win.screen, win.visible)]
        out["highlight"] = [names[j] for j in hl]
    if win.inset_screen is not None and st.session.source is not None:
        out["performer"] = {"joints": list(st.session.source.topology.skeleton.names),
                            "screen": np.round(win.inset_screen, 2).tolist()}
    return out


def bench_report(win) -> dict:
    """The --bench figures: frame times and their parts, each input and when it showed."""
    def stats(xs):
        a = np.asarray(xs[10:] if len(xs) > 20 else xs, np.float64) * 1e3
        if a.size == 0:
            return {}
        return {"p50_ms": round(float(np.percentile(a, 50)), 3), "p99_ms": round(float(np.percentile(a, 99)), 3),
                "mean_ms": round(float(a.mean()), 3)}
    lat = [1e3 * (i["shown"] - i["received"]) for i in win.inputs]
    return {"frames": win.frames, "window": list(win.window_size), "viewport": list(win.layout.viewport),
            "lod": win.lod, "drawn_vertices": win.drawn_vertices,
            "msaa": win.msaa, "gl": win.renderer.gl_info(), "frame": stats(win.frame_times),
            "parts": {k: stats(v) for k, v in win.work.items()},
            "input_to_frame_ms": [round(x, 3) for x in lat], "inputs": win.inputs[-50:]}
