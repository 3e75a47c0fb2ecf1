"""Replaying a kiosk run from its session log (``kiosk-sessions.jsonl``): every creature's
session commands, at the ticks they ran, against the same visitors — the rules are not run
again, the log is the record. A simulated day (``--simulate SEED``) replays to the same poses
bit for bit (each session's ``poses_sha256``); a live day's log replays its commands, but the
children are not in it: the kiosk never keeps raw capture.
"""
from __future__ import annotations

import json
import logging

from animesh.app.kiosk.director import Stage
from animesh.app.kiosk.stage import KioskSession
from animesh.engine.errors import UserError

log = logging.getLogger("animesh.kiosk")

# What building a creature does before the kiosk opens (app.kiosk.kiosk.Kiosk._stage).
BUILD = ("load", "stage", "source", "bind", "match", "select", "record_start", "record_stop", "release")
ENTRY_FIELDS = ("tick", "t", "do", "ok", "result", "error", "creature")
SKIPPED = ("save", "export")  # a replay writes no files


def read_session_log(path) -> dict[str, list[dict]]:
    """Creature name → its entries, in order, from a kiosk session log (JSON lines)."""
    out: dict[str, list[dict]] = {}
    with open(path, encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                e = json.loads(line)
            except json.JSONDecodeError as err:
                raise UserError(f"{path} line {n}: not a JSON object ({err.msg})") from None
            out.setdefault(e.get("creature", ""), []).append(e)
    return out


def arguments(entry: dict) -> dict:
    return {k: v for k, v in entry.items() if k not in ENTRY_FIELDS}


def _play(session: KioskSession, entry: dict) -> dict:
    while session.next_tick < entry["tick"]:
        session.step()
    return session.execute(entry["do"], arguments(entry))


def replay_stage(kiosk, c, entries: list[dict]) -> Stage:
    """Build creature ``c`` as the logged run built it; the rest of its entries wait in
    ``stage.pending`` for the LogPlayer."""
    session = KioskSession(kiosk.people, name=c.name)
    pending = list(entries)
    while pending and pending[0]["do"] in BUILD:
        done = _play(session, pending.pop(0))
        if not done["ok"]:
            raise UserError(f"replay of {c.name}: {done['do']} failed: {done['error']}")
        if done["do"] == "release":
            break
    session.own_takes = len(session.character.takes) if session.character is not None else 0
    return Stage(c.name, session, c, pending=pending)


class LogPlayer:
    """Stands in for the Director: each frame, the device routes as the run had them, then each
    creature's logged commands due at its next tick. ``mismatches`` counts entries whose outcome
    (ok or not) differs from the log's."""

    def __init__(self, stages: list[Stage], routes: list, replay: dict) -> None:
        self.stages, self.routes = stages, routes
        self.performers: dict = {}
        self.screen = "replay"
        self.joined: dict[tuple, str] = {}
        self.mismatches = 0

    def update(self, now: float) -> str:
        assigned = set(self.joined.values())
        for r in self.routes:
            r.update(now, assigned)
        for st in self.stages:
            s = st.session
            while st.pending and st.pending[0]["tick"] <= s.next_tick:
                e = st.pending.pop(0)
                if e["do"] in SKIPPED:
                    continue
                done = s.execute(e["do"], arguments(e))
                if done["ok"] != e["ok"]:
                    self.mismatches += 1
                    log.warning("replay %s tick %d %s: %s, the log says %s", st.name, e["tick"], e["do"],
                                done.get("error", "ok"), e.get("error", "ok"))
                if e["do"] == "join" and done["ok"]:
                    self.joined[(st.name, e["performer"])] = e["person"]
                elif e["do"] == "leave":
                    self.joined.pop((st.name, e["performer"]), None)
        return self.screen

    def done(self) -> bool:
        return not any(st.pending for st in self.stages)

    def status(self, now: float) -> dict:
        return {"screen": self.screen, "pending": sum(len(st.pending) for st in self.stages),
                "mismatches": self.mismatches}
