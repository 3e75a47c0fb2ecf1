"""Running the kiosk on simulated visitors, headless, for the kiosk tests: a config in a
temporary state folder, a plan of visitors, the state log read back."""
from __future__ import annotations

import json
from pathlib import Path

from animesh.app.kiosk.config import config_from_dict
from animesh.app.kiosk.kiosk import Kiosk
from animesh.app.kiosk.visitors import Move, Outage, Visitor, VisitPlan


def kiosk_config(state_dir, **tables):
    """The default config with ``state_dir``, no status endpoint, and ``tables`` merged in
    (``kiosk={...}``, ``creature=[...]``...)."""
    raw = {"kiosk": {"state_dir": str(state_dir)}, "status": {"listen": ""}}
    for name, value in tables.items():
        if isinstance(value, dict):
            raw.setdefault(name, {}).update(value)
        else:
            raw[name] = value
    return config_from_dict(raw, str(Path(state_dir) / "kiosk.toml"))


def child(user: int, arrive: float, pose: str, play: float = 4.0, x: float = 0.0, cycle: bool = False,
          extra=(), goodbye: bool = True) -> Visitor:
    """A child who walks in, holds ``pose`` (2.6 s), plays ``play`` seconds (``extra`` moves
    after), and walks out; ``cycle``: first the pose briefly, the raise gesture, the pose again."""
    moves = [Move("enter", 1.5), Move("hold", 0.6, pose="down")]
    if cycle:  # the pose held less than the dwell, then the gesture
        moves += [Move("hold", 0.7, pose=pose), Move("hold", 0.4, pose="down"), Move("raise", 1.0),
                  Move("hold", 0.4, pose="down")]
    moves += [Move("hold", 2.6, pose=pose), Move("play", play, pose=pose), *extra, Move("leave", 1.5)]
    return Visitor(user, arrive, moves, x=x, z=2.2, height=1.25, side=1.0 if x >= 0 else -1.0, goodbye=goodbye,
                   seed=100 + user)


def hold_start(v: Visitor) -> float:
    """When the child began to hold the pose they play with, without a move between (the
    dwell counts from then)."""
    t = start = v.arrive
    pose = None
    for m in v.moves:
        if m.kind == "play":
            break
        if m.kind != "hold" or m.pose != pose:
            start, pose = t, (m.pose if m.kind == "hold" else None)
        t += m.seconds
    return start


def run_plan(cfg, visitors, outages=(), seconds: float = 30.0, on_frame=None, draw: bool = False, **kw):
    """A kiosk on these visitors for ``seconds`` of kiosk time after it opens; returns it (not
    closed: the caller closes it)."""
    plan = VisitPlan(list(visitors), [Outage(*o) for o in outages], seconds + 60.0)
    k = Kiosk(cfg, plan=plan, window=False, draw=draw, status=False, watchdog=False, stderr=False, **kw)
    k.run_simulated(seconds, on_frame=on_frame)
    return k


def events(state_dir, kind: str | None = None) -> list[dict]:
    """The state log's events (of one kind)."""
    out = []
    for line in (Path(state_dir) / "kiosk-state.jsonl").read_text().splitlines():
        e = json.loads(line)
        if kind is None or e["event"] == kind:
            out.append(e)
    return out


def screens(state_dir) -> list[str]:
    return [e["screen"] for e in events(state_dir, "screen")]


def start_window_kiosk(config_path, display: str, log_path):
    """``animesh kiosk --config CONFIG`` in a child process with its window on X ``display``
    (never headless), its output into ``log_path``. Returns the Popen (the open log is
    ``proc.log``, closed by whoever ends the process)."""
    import os
    import subprocess
    import sys
    env = dict(os.environ, DISPLAY=display)
    env.pop("ANIMESH_HEADLESS", None)
    log = open(log_path, "w")
    proc = subprocess.Popen([sys.executable, "-m", "animesh.app.cli", "kiosk", "--config", str(config_path)],
                            env=env, stdout=log, stderr=subprocess.STDOUT)
    proc.log = log
    return proc


def window_kiosk_config(tmp_path, udp: int, http: int, audience: int | None = None, grace: float = 3.0,
                        size: tuple[int, int] = (480, 270), extra: str = "") -> Path:
    """``tmp_path/kiosk.toml`` for a kiosk with its window (``size``, 30 fps), its state in
    ``tmp_path/state``, an OSCeleton route on UDP ``udp``, the status endpoint on ``http``, the
    audience server on ``audience`` (None: none), a watchdog that lets a paused process be, and
    the TOML ``extra`` tables; returns its path."""
    cfg = Path(tmp_path) / "kiosk.toml"
    aud = f'[audience]\nlisten = "127.0.0.1:{audience}"\n' if audience is not None else ""
    cfg.write_text(f"""
[kiosk]
state_dir = "{Path(tmp_path) / 'state'}"
grace_seconds = {grace}
[screen]
width = {size[0]}
height = {size[1]}
fps = 30
[status]
listen = "127.0.0.1:{http}"
{aud}{extra}[watchdog]
stall_seconds = 60.0
[[device]]
route = "osceleton"
port = {udp}
""")
    return cfg
