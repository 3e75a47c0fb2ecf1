"""``animesh demo --matching``: the paper's core workflow on the squid.

A performer strikes a pose; every tick the match system ranks it against the squid and the demo
highlights the part under the cursor (all joints of the candidate's target branches) and names
it in a text line; the performer cycles through the candidates and selects one, which binds it
and starts live transfer: that part now moves with them.

Headless, a scripted performer (:data:`SCRIPT`) cycles every 0.6 s and selects at 2.4 s; in a
window the keys do it (N / P cycle, Enter selects, M turns matching back on), and ``--script``
makes the script press those keys. The performer is drawn as a small stick figure beside the
squid, seen as in a mirror when the ranking mirrors it, with the branches the candidate pairs
highlighted too.
"""
from __future__ import annotations

import dataclasses
import os
import re
import time

import numpy as np

from animesh.app.demo_output import parse_size, process_age, write_outputs
from animesh.app.gif import contact_sheet, write_gif, write_png
from animesh.app.session.live import live_session
from animesh.engine.clock import DEFAULT_DT, RealtimeDriver
from animesh.engine.errors import UserError
from animesh.engine.jit import prepare
from animesh.scenes.scene_cache import squid
from animesh.systems import match_system as ms
from animesh.systems import puppet
from animesh.systems.capture import ensure_capture
from animesh.systems.fk import forward_kinematics
from animesh.systems.layout import skinned_mesh
from animesh.systems.render.renderer import Camera, Renderer, display_available
from animesh.systems.retarget.live import source_world_pose

DEFAULT_SECONDS = 5.0
# (engine time in seconds, action): what the scripted performer does.
SCRIPT = ((0.6, "next"), (1.2, "next"), (1.8, "next"), (2.4, "select"))
KEY_HELP = "keys: N next candidate, P previous, Enter select (live transfer), M match again, Esc quit"
# Where the performer's stick figure stands (world units of the squid's scene), and how tall.
FIGURE_ANCHOR = np.array([-0.95, 0.0, 0.0])
FIGURE_HEIGHT = 0.5


def trimmed_clip(clip, first: int = 1):
    """The clip from frame ``first`` on, its times starting at 0 (frame 0 of a CMU take is its
    T-pose: a performer does not stand like that while choosing)."""
    return clip if clip.frame_count <= first else clip.from_frame(first)


def branch_label(names: list[str]) -> str:
    """A short name for a target branch (joint names root→tip): its tip's name without the
    trailing ``_<number>`` (``arm2_8`` → ``arm2``)."""
    return re.sub(r"_\d+$", "", names[-1]) or names[-1]


class MatchingSession:
    """The World of the demo: the character, one source, the puppet schedule plus the match
    system, matching on from the start and nothing bound.

    ``frame(dt)`` advances the loop by dt seconds (0 for the first frame) and runs the
    performer script's due actions when ``script`` is true; ``act(name)`` performs one of
    "next", "prev", "select", "restart". ``shown`` lists every candidate the text line showed,
    in order, ``selected`` the last selection (dicts, for telemetry.json)."""

    def __init__(self, character, source, *, top: int = 8, strategy: str = "stop", script: bool = True,
                 with_skin: bool = True, dt: float = DEFAULT_DT, mirror: bool | None = None) -> None:
        self.character = character
        self.source = source
        self.strategy = strategy
        self.script = list(SCRIPT) if script else []
        self.live = live_session(character, source, dt=dt)  # the Session it runs
        self.with_skin = with_skin
        self.world, self.loop, self.ce, self.se = (self.live.world, self.live.loop, self.live.ce,
                                                   self.live.se)
        self.state = ms.start_matching(self.world, self.se, self.ce, top=top, mirror=mirror)
        self.tap = ensure_capture(self.world, self.se)  # the newest frame ingest captured
        self.shown: list[dict] = []
        self.selected: dict | None = None
        self.selections: list[dict] = []
        self.frames = 0
        self._last_key = None
        sk = source.topology.skeleton
        rest, _ = forward_kinematics(sk)
        span = float(np.ptp(rest[:, 1])) or float(sk.size())
        self._fig_scale = FIGURE_HEIGHT / max(span, 1e-9)
        self._fig_root = int(sk.roots()[0])
        # The rest pose's feet below its root: the figure stands on FIGURE_ANCHOR with its root
        # that high above it (a BVH root's OFFSET is often 0 while its frames carry the height).
        self._fig_drop = float(rest[self._fig_root, 1] - rest[:, 1].min())

    @property
    def telemetry(self):
        return self.loop.schedule.telemetry

    @property
    def time(self) -> float:
        return float(self.loop.clock.time)

    @property
    def results(self):
        return self.world.resource(ms.RESULTS)

    @property
    def cycling(self) -> bool:
        return bool(self.state.active)

    def frame(self, dt: float) -> None:
        self.live.frame(dt, draw=self.with_skin)
        if self.script:
            while self.script and self.script[0][0] <= self.time + 1e-9:
                self.act(self.script.pop(0)[1])
        self._note_shown()
        self.frames += 1

    def act(self, name: str) -> None:
        """One performer action: "next" / "prev" (cycle; ignored while not matching), "select"
        (bind the candidate under the cursor), "restart" (matching back on; the bound part keeps
        moving until the next selection replaces it)."""
        if name in ("next", "prev"):
            if self.state.active and self.results is not None:
                ms.cycle(self.world, 1 if name == "next" else -1)
                self._note_shown(by="cycle")
        elif name == "select":
            if not self.state.active:
                return
            cur = self.state.current
            if cur is None:
                return  # nothing ranked yet: a key pressed too early does nothing
            try:
                link = ms.select(self.world, self.strategy)
            except UserError as e:
                print(f"cannot select {self.describe(cur)}: {e}")
                return
            entry = self._entry(cur)
            entry["bound"] = [{"source": list(s), "target": list(t)} for s, t in zip(
                (c.names for c in link.chains), link.targets)]
            self.selected = entry
            self.selections.append(entry)
        elif name == "restart":
            self.state.active = True
            self._last_key = None
        else:
            raise ValueError(f"unknown action {name!r}")

    # ---- what is shown ----------------------------------------------------------------
    def _target_names(self, match) -> list[list[str]]:
        names = self.character.skeleton.names
        return [[names[j] for j in match.candidate.branches[t].joints] for _, t in match.pairs]

    def describe(self, match) -> str:
        res = self.results
        count = res.count if res is not None else 0
        labels = ", ".join(branch_label(b) for b in self._target_names(match))
        return f"match {match.rank + 1}/{count} score {match.score:.2f} level {match.level}: {labels}"

    def _entry(self, match, by: str = "") -> dict:
        e = {"t": round(self.time, 4), "frame": self.frames, "rank": match.rank, "score": round(match.score, 6),
             "level": match.level, "root": self.character.skeleton.names[match.root],
             "label": ", ".join(branch_label(b) for b in self._target_names(match)),
             "targets": self._target_names(match)}
        if by:
            e["by"] = by
        return e

    def _note_shown(self, by: str = "ranking") -> None:
        cur = self.state.current if self.state.active else None
        if cur is None:
            return
        if cur.key() != self._last_key:
            self.shown.append(self._entry(cur, by))
            self._last_key = cur.key()

    def text(self) -> str:
        """The frame's text line: the candidate under the cursor and what the performer does
        (ASCII only: the frame font may lack a dash)."""
        if self.state.active:
            cur = self.state.current
            if cur is None:
                notes = self.results.notes if self.results is not None else []
                return "matching: " + (notes[-1] if notes else "waiting for the performer's first frame")
            return f"{self.describe(cur)} - cycling"
        if self.selected is not None:
            s = self.selected
            return f"selected: match {s['rank'] + 1} score {s['score']:.2f} level {s['level']}: {s['label']} - live transfer"
        return "matching is off"

    def highlight_targets(self) -> list[int]:
        """Character joint indices to highlight: the candidate's target branches while
        cycling, the bound chains (with their branch root) after a selection."""
        sk = self.character.skeleton
        if self.state.active:
            cur = self.state.current
            if cur is None:
                return []
            return sorted({int(j) for _, t in cur.pairs for j in cur.candidate.branches[t].joints})
        if self.selected is None:
            return []
        return sorted({sk.index(n) for b in self.selected["targets"] for n in b})

    def highlight_source(self) -> list[int]:
        """Source joint indices of the branches the shown candidate pairs (or the bound chains)."""
        r = self.state.ranking
        if self.state.active:
            cur = self.state.current
            if cur is None or r is None or r.source is None:
                return []
            return sorted({int(j) for i, _ in cur.pairs for j in r.source.branches[i].joints})
        if self.selected is None:
            return []
        sk = self.source.topology.skeleton
        return sorted({sk.index(n) for b in self.selected["bound"] for n in b["source"]})

    def figure(self) -> np.ndarray | None:
        """(J, 3) world positions of the performer's stick figure beside the squid: the newest
        source frame, its root held in place, scaled to FIGURE_HEIGHT; screen-mirrored (x
        negated) when the ranking mirrors the source, so the figure is what the performer sees."""
        fr = self.tap.latest
        if fr is None:
            return None
        wp, _ = source_world_pose(self.source.topology.skeleton, fr)
        wp = np.array(wp, np.float64)
        if not np.all(np.isfinite(wp)):
            return None
        root = wp[self._fig_root]
        local = wp - root + np.array([0.0, self._fig_drop, 0.0])
        if self.state.mirror:
            local[:, 0] = -local[:, 0]
        local[:, 2] = 0.0  # a flat figure: depth would only move it in and out of focus
        return local * self._fig_scale + FIGURE_ANCHOR

    def summary(self) -> dict:
        return {"strategy": self.strategy, "match_ms": ms.tick_stats(self.state),
                "count": self.results.count if self.results is not None else 0,
                "shown": self.shown, "selected": self.selected, "selections": self.selections,
                "notes": sorted(set(self.results.notes)) if self.results is not None else []}


def overlay(session: MatchingSession, joints, rows):
    """Positions, parents and highlight indices for the renderer: every squid joint (small),
    then the performer's figure."""
    sk = session.character.skeleton
    pos = joints.columns["world_pos"][rows]
    par = sk.parent.astype(np.int16)
    hl = session.highlight_targets()
    fig = session.figure()
    if fig is None:
        return pos, par, hl
    src_par = session.source.topology.skeleton.parent.astype(np.int64)
    base = sk.joint_count
    par2 = np.where(src_par >= 0, src_par + base, -1).astype(np.int16)
    hl = hl + [base + j for j in session.highlight_source()]
    return np.concatenate([pos, fig]), np.concatenate([par, par2]), hl


def _key_handler(session: MatchingSession):
    from pyglet.window import key

    actions = {key.N: "next", key.RIGHT: "next", key.P: "prev", key.LEFT: "prev", key.ENTER: "select",
               key.RETURN: "select", key.M: "restart"}

    def on_key_press(symbol, modifiers):
        name = actions.get(symbol)
        if name is None:
            return None  # Escape and the rest: the window's own handlers
        session.act(name)
        return True
    return on_key_press, {v: k for k, v in reversed(list(actions.items()))}


def run(args, source, seconds: float) -> int:
    """The ``--matching`` demo: ``source`` is an opened-or-not Source (the trimmed walk or a
    device); ``seconds`` 0 in a window: until it is closed."""

    width, height = parse_size(args.size)
    character = squid(args.vertices)
    warm = prepare(puppet.frame_kernels([character], [source]) + list(ms.KERNELS),
                   verbose=getattr(args, "verbose", False))
    has_display, _ = display_available()
    headless = args.headless or not has_display
    session = MatchingSession(character, source, script=headless or args.script, mirror=getattr(args, "mirror", None))
    cam = character.meta.get("camera", {})
    camera = Camera(eye=cam.get("eye", (0, 0.2, 4.5)), target=cam.get("target", (0, 0.2, 0)),
                    up=cam.get("up", (0, 1, 0)), aspect=width / height)
    renderer = Renderer(width, height, headless=True if headless else None, antialias="msaa" if headless else "auto")
    joints = session.world.table("joints")
    rows = joints.rows(session.ce)
    skin = character.skin
    tel = session.telemetry

    def draw():
        pos, par, hl = overlay(session, joints, rows)
        text = None
        if args.overlay:
            mstat = session.state.tick_seconds
            rank_ms = 1e3 * float(np.median(list(mstat)[-120:])) if mstat else 0.0
            text = f"{session.text()}\nt {session.time:5.2f} s   ranking {rank_ms:4.2f} ms / tick"
        t0 = time.perf_counter()
        verts, norms = skinned_mesh(session.world, session.ce)
        img = renderer.render(verts, norms, skin.triangles, pos, par, camera, colors=skin.colors,
                              highlight_joints=hl, readback=headless, overlay_scale=0.45, text=text)
        tel.record("render", time.perf_counter() - t0)
        return img

    printed = selections_printed = 0
    first_frame_s = None

    def after_frame():
        """What every shown frame is followed by: the first-frame time, and a line for each
        candidate shown and each selection made since the last frame."""
        nonlocal printed, selections_printed, first_frame_s
        if first_frame_s is None:
            first_frame_s = process_age()
        for e in session.shown[printed:]:
            print(f"  t {e['t']:5.2f} s  showing match {e['rank'] + 1}: {e['label']} (score {e['score']:.2f}, "
                  f"level {e['level']})")
        printed = len(session.shown)
        if len(session.selections) > selections_printed:
            print(f"  t {session.time:5.2f} s  {session.text()}")
            selections_printed = len(session.selections)

    frames: list = []
    gif = still = None
    if headless:
        os.makedirs(args.out, exist_ok=True)
        n = max(int(round(seconds * args.fps)), 30)
        start = time.perf_counter()
        for i in range(n):
            if args.device:
                time.sleep(max(start + i / args.fps - time.perf_counter(), 0.0))
            session.frame(0.0 if i == 0 else 1.0 / args.fps)
            frames.append(draw())
            after_frame()
        gif = write_gif(os.path.join(args.out, "matching.gif"), frames, fps=args.fps)
        still = write_png(os.path.join(args.out, "matching.png"), contact_sheet(_sheet_frames(frames, session), cols=4))
    else:
        renderer.open_window("animesh — pose to choose")
        handler, keys = _key_handler(session)
        if renderer.window is not None:
            renderer.window.push_handlers(on_key_press=handler)
        if session.script and renderer.window is not None:
            # In a window the script presses the keys, so the key handlers are what it tests.
            win, script = renderer.window, session.script
            session.script = []
        else:
            win, script = None, []
        print(KEY_HELP)
        driver = RealtimeDriver(session.live, fps=args.fps)
        opened = time.perf_counter()

        def on_frame(w):
            while script and script[0][0] <= session.time + 1e-9:
                win.dispatch_event("on_key_press", keys[script.pop(0)[1]], 0)
            session._note_shown()
            session.frames += 1
            draw()
            renderer.present()
            after_frame()
            if seconds:
                # A scripted window runs until its script is done, on a slow machine too (where the
                # engine's time falls behind the clock), but never more than four times as long.
                elapsed = time.perf_counter() - opened
                if (elapsed >= seconds and not script) or elapsed >= 4 * seconds:
                    return False
            return not renderer.has_exit
        driver.run(seconds=None, on_frame=on_frame)
    st = dataclasses.replace(source.status)
    source.close()
    summary = tel.summary()
    out = {"backend": renderer.backend, "gl": renderer.gl_info(),
           "frames_rendered": summary["systems"].get("render", {}).get("n"),
           "first_frame_s": round(first_frame_s or 0.0, 3), "jit_warmup_s": {k: round(v, 4) for k, v in warm.items()},
           "vertices": skin.vertex_count, "joints": character.skeleton.joint_count,
           "matching": session.summary(), "telemetry": summary,
           "source": {"name": getattr(source, "name", ""), "state": st.state, "frames": st.frames,
                      "dropped": st.dropped, "faults": st.faults, "reason": st.reason}}
    renderer.close()
    write_outputs(args.out, out, gif, still, len(frames), width, height)
    m = out["matching"]["match_ms"]
    if m.get("n"):
        print(f"match system: ranking p50 {m['p50_ms']:.3f} ms, p99 {m['p99_ms']:.3f} ms over {m['n']} ticks "
              f"({out['matching']['count']} candidate matches per frame)")
    return 0


def _sheet_frames(frames: list, session: MatchingSession) -> list:
    """Eight frames for the contact sheet: one per candidate shown while cycling (the frame it
    first appeared in, a few frames on), then frames spread over the live transfer."""
    n = len(frames)
    picks = []
    sel = session.selections[0]["frame"] if session.selections else n
    for e in session.shown:
        if e["frame"] < sel:
            picks.append(min(e["frame"] + 2, sel - 1, n - 1))
    picks = sorted(set(p for p in picks if 0 <= p < n))[:4]
    rest = 8 - len(picks)
    if sel < n and rest > 0:
        picks += [int(round(x)) for x in np.linspace(sel, n - 1, rest)]
    else:
        picks += [int(round(x)) for x in np.linspace(0, n - 1, rest)]
    return [frames[i] for i in sorted(set(picks))][:8]
