"""Replaying a kiosk run from its session log (``kiosk-sessions.jsonl``): every creature's
session commands, at the ticks they ran, against the same visitors — the rules are not run
again, the log is the record. A simulated day (``--simulate SEED``) replays to the same poses
bit for bit (each session's ``poses_sha256``); a live day's log replays its commands, but the
children are not in it: the kiosk never keeps raw capture. A creature drawn at the drawing
station that day is made again from its logged sketch edits at the tick it was made (or, when
the day started with it loaded from its file, from that file, if it is still there).
"""
from __future__ import annotations

import json
import logging

from animesh.app.kiosk.director import Stage
from animesh.app.kiosk.drawn import DRAWN_PREFIX, drawn_creature_cfg, fast_forward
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


def made_at(entries: list[dict]) -> int:
    """The tick a drawn creature came on the stage: its first command after its ``stage``
    setting (the sketch edits), or 0 when it was loaded from its file at the start."""
    first = next((e for e in entries if e["do"] != "stage"), None)
    return 0 if first is None or first["do"] == "load" else int(first["tick"])


def drawn_stage(kiosk, name: str, entries: list[dict], tick: int) -> tuple[Stage | None, str]:
    """Creature ``name`` drawn that day, made again as the run made it: its settings and file
    load at tick 0, then at ``tick`` (the other creatures' tick) the rest of its entries wait
    in ``stage.pending``. Returns (the stage, "") or (None, why it could not be made)."""
    session = KioskSession(kiosk.people, name=name)
    pending = list(entries)
    path = next((e.get("path") or e.get("target") for e in entries if e["do"] in ("save", "load")), "")
    while pending and pending[0]["tick"] == 0 and pending[0]["do"] in ("stage", "load"):
        e = pending.pop(0)
        done = session.execute(e["do"], arguments(e))
        if not done["ok"]:
            session.close()
            return None, f"{e['do']}: {done['error']}"
    fast_forward(session, tick)
    session.own_takes = 0  # as the run had it: a drawing comes with no takes of its own
    return Stage(name, session, drawn_creature_cfg(kiosk.cfg, name, path), pending=pending), ""


class LogPlayer:
    """Stands in for the Director: each frame, the device routes as the run had them, then each
    creature's logged commands due at its next tick; a creature drawn that day comes on the
    stage at the tick it did. ``mismatches`` counts entries whose outcome (ok or not) differs
    from the log's, and drawn creatures that could not be made again."""

    def __init__(self, kiosk, replay: dict) -> None:
        self.kiosk = kiosk
        self.stages, self.routes = kiosk.stages, kiosk.routes
        self.performers: dict = {}
        self.screen = "replay"
        self.joined: dict[tuple, str] = {}
        self.mismatches = 0
        names = {st.name for st in self.stages}
        # A drawing whose sketch edits were refused never came on the stage.
        self.undrawn = {n: e for n, e in replay.items() if n.startswith(DRAWN_PREFIX) and n not in names and e
                        and all(x["ok"] for x in e if x["do"] == "edit")}

    def _draw_due(self) -> None:
        if not self.undrawn:
            return
        tick = max(st.session.next_tick for st in self.stages)
        for name, entries in list(self.undrawn.items()):
            if made_at(entries) > tick:
                continue
            del self.undrawn[name]
            stage, why = drawn_stage(self.kiosk, name, entries, tick)
            if stage is None:
                self.mismatches += 1
                log.warning("replay %s: the drawn creature could not be made again: %s", name, why)
            else:
                self.stages.append(stage)

    def update(self, now: float) -> str:
        assigned = set(self.joined.values())
        for r in self.routes:
            r.update(now, assigned)
        self._draw_due()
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
        return not self.undrawn and not any(st.pending for st in self.stages)

    def status(self, now: float) -> dict:
        return {"screen": self.screen, "pending": sum(len(st.pending) for st in self.stages)
                + sum(len(e) for e in self.undrawn.values()), "mismatches": self.mismatches}
