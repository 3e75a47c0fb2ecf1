"""The studio's takes and timeline (mixed into :class:`app.studio.controller.Studio`): record
after a count-in, play, pause, seek, loop and its in and out points, and each take's lane:
mute, solo, delete, rename, split at the playhead, trim, move in time, paste onto another
chain. A take's lane shows where its motion plays now (a time shift moves it), the parts it
drives and whether it is muted."""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Lane:
    """What the timeline shows of one take: where its motion plays now (a time shift moves
    it), the parts it drives, whether it is muted."""

    name: str
    part: str
    parts: list[str]
    start: float
    duration: float
    muted: bool
    layer: int
    chains: list[list[str]] = field(default_factory=list)

    def to_json(self) -> dict:
        return {"name": self.name, "part": self.part, "parts": self.parts, "start": round(self.start, 6),
                "duration": round(self.duration, 6), "muted": self.muted, "layer": self.layer,
                "joints": sorted({n for c in self.chains for n in c})}


def lanes_of(character) -> list[Lane]:
    """One Lane per take of ``character``, in recording order."""
    out = []
    if character is None:
        return out
    for t in character.takes:
        chains = [c for c in character.chains if c.track in t.tracks]
        start = character.take_start(t)
        parts = sorted({c.target_joints[0] for c in chains}) or [t.part]
        out.append(Lane(t.name, t.part, parts, float(start), float(t.duration), bool(t.muted), int(t.layer),
                        [list(c.target_joints) for c in chains]))
    return out



def covering_roots(skeleton, roots) -> list[str]:
    """The names in ``roots`` that are not inside another one's sub-tree (so a time shift of
    each moves every chain once)."""
    idx = sorted({skeleton.index(r) for r in roots})
    keep = []
    for j in idx:
        a, inside = int(skeleton.parent[j]), False
        while a >= 0:
            if a in idx:
                inside = True
                break
            a = int(skeleton.parent[a])
        if not inside:
            keep.append(skeleton.names[j])
    return keep



class TakeActions:
    """Needs ``self.session``, ``self.command``, ``self.edit``, ``self.group``, ``self.character``,
    ``self.timeline`` and the studio's ``count_in_*`` and ``selected_take``."""

    def lanes(self) -> list[Lane]:
        return lanes_of(self.character)

    @property
    def playhead(self) -> float:
        """Where the next tick's playhead is, wrapped at the loop's out point as the timeline
        system will wrap it (a status between two ticks never shows it past the loop)."""
        return round(float(self.timeline.shown_at(self.session.next_tick, *self.loop_points())), 6)

    def record(self) -> dict | None:
        """Start a take after the count-in (or at once), or stop the one being recorded; while
        counting in, cancel."""
        if self.session.recording:
            return self.command("record_stop")
        if self.count_in_end is not None:
            self.count_in_end = None
            self.message, self.message_ok = "record: count-in cancelled", True
            return None
        if self.count_in_seconds <= 0 or self.session.link is None or not any(self.session.link.targets):
            return self.command("record_start")  # at once (or refused with the reason)
        self.count_in_end = self.session.time + float(self.count_in_seconds)
        self.message, self.message_ok = f"recording in {self.count_in_seconds:g} s", True
        return None

    def play_toggle(self) -> dict:
        return self.command("pause" if self.timeline.playing else "play")

    def seek(self, t: float) -> dict:
        return self.command("seek", {"t_timeline": round(max(float(t), 0.0), 6)})

    def loop_toggle(self) -> dict:
        return self.command("loop", {"on": not self.timeline.loop})

    def _lane(self, take: str | None) -> Lane | None:
        return next((ln for ln in self.lanes() if ln.name == take), None)

    def mute(self, take: str, muted: bool | None = None) -> dict | None:
        lane = self._lane(take)
        if lane is None:
            return self.edit("set_take", take=take, muted=bool(muted))
        return self.edit("set_take", take=take, muted=(not lane.muted) if muted is None else bool(muted))

    def solo(self, take: str) -> dict | None:
        """Only ``take`` plays: the others are muted, it is unmuted (one undo)."""
        cmds = [("edit", {"op": "set_take", "take": ln.name, "muted": ln.name != take})
                for ln in self.lanes() if ln.muted != (ln.name != take)]
        if not cmds:
            return None
        return self.group(cmds)

    def delete_take(self, take: str) -> dict:
        entry = self.edit("remove_take", take=take)
        if entry["ok"] and self.selected_take == take:
            self.selected_take = None
        return entry

    def shift_take(self, take: str, seconds: float) -> dict | None:
        """Move a take in time: a ``time_shift`` of each part its chains drive (one undo)."""
        lane = self._lane(take)
        if lane is None or abs(seconds) < 1e-6 or self.character is None:
            return None
        seconds = max(float(seconds), -lane.start)  # not before the timeline's start
        roots = covering_roots(self.character.skeleton, [c[0] for c in lane.chains] or [lane.part])
        return self.group([("edit", {"op": "time_shift", "part": r, "seconds": round(seconds, 6)}) for r in roots])

    def paste_take(self, take: str, target_chain: list[str]) -> dict | None:
        """Paste the motion of ``take``'s first chain onto ``target_chain`` (root→tip)."""
        lane = self._lane(take)
        if lane is None or not lane.chains:
            self.message, self.message_ok = f"paste: no take {take!r} to paste", False
            return None
        return self.edit("paste_motion", **{"from": lane.chains[0], "to": list(target_chain)})

    def rename_take(self, take: str, new: str) -> dict:
        selected = self.selected_take
        entry = self.edit("rename_take", take=take, to=new)
        if entry["ok"] and selected == take:
            self.selected_take = new
        return entry

    def _take_here(self, take: str | None) -> str | None:
        """``take``, else the selected take, else the one take under the playhead."""
        if take is not None:
            return take
        if self.selected_take is not None:
            return self.selected_take
        head = self.playhead
        under = [ln.name for ln in self.lanes() if ln.start < head < ln.start + ln.duration]
        return under[0] if len(under) == 1 else None

    def split_take(self, take: str | None = None) -> dict | None:
        """Split ``take`` (default: the selected one, or the one under the playhead) at the
        playhead; the second half is selected."""
        take = self._take_here(take)
        if take is None:
            self.message, self.message_ok = "split: select a take (click its bar) to split at the playhead", False
            return None
        before = {t.name for t in self.character.takes} if self.character is not None else set()
        entry = self.edit("split_take", take=take, at=self.playhead)
        if entry["ok"]:
            self.selected_take = next((t.name for t in self.character.takes if t.name not in before), take)
        return entry

    def trim_take(self, take: str | None = None, start: float | None = None, end: float | None = None) -> dict | None:
        """Trim ``take`` (default: the selected one) to start or end at the given timeline times."""
        take = self._take_here(take)
        if take is None:
            self.message, self.message_ok = "trim: select a take (click its bar) first", False
            return None
        fields = {k: round(max(float(v), 0.0), 6) for k, v in (("start", start), ("end", end)) if v is not None}
        return self.edit("trim_take", take=take, **fields)

    def loop_points(self) -> tuple[float, float]:
        """(in, out) of the loop in timeline seconds (out: the end of the last take unless set)."""
        return self.character.loop_points() if self.character is not None else (0.0, 0.0)

    def set_loop(self, start: float | None = None, end: float | None = None) -> dict | None:
        """Move the loop's in (``start``) or out (``end``) point, the other one kept; both
        None clears them (the loop runs over every take)."""
        ch = self.character
        if ch is None:
            self.message, self.message_ok = "loop: open a character first", False
            return None
        lp = ch.meta.get("loop") or {}
        a = lp.get("in") if start is None else round(max(float(start), 0.0), 6)
        b = lp.get("out") if end is None else round(max(float(end), 0.0), 6)
        if start is None and end is None:
            a = b = None
        return self.edit("set_loop", **{k: v for k, v in (("in", a), ("out", b)) if v is not None})

