"""A creature on the kiosk's stage: one Session (its World, its character, its edit log) that
several performers drive at once, each through a source of their own, on parts that never
overlap.

:class:`KioskSession` extends the session's commands (:data:`KIOSK_COMMANDS`) with what a
kiosk does, so every kiosk action is a logged session command that replays headless:

- ``join`` (``performer``, ``person``): the person's source becomes a source entity of this World;
- ``cycle_part`` (``performer``, ``skip``): the performer's gesture; that option is skipped while
  they choose;
- ``take_part`` (``performer``, ``pairs``, ``body?``): bind chains live for them; refused when
  another performer holds a joint of the part or of what hangs below it;
- ``record_part`` (``performer``): start a take of their chains (``record_stop`` ends it);
- ``leave`` (``performer``): their source entity goes, and with it the live link: the part is free;
  when they walked the creature about, the performer who joined first among those still
  driving takes the travel over from where the creature stands; with nobody left it eases back
  to its place over ``HOME_GLIDE_SECONDS`` (a child who joins meanwhile walks it on from there);
- ``keep_takes`` (``count``): keep the creature's own takes and the newest ``count`` visitor
  takes, one after another on the timeline; the edit log starts afresh;
- ``stage`` (``root_motion``, ``half_width``): the first performer's travel moves the creature
  (off, scale or copy), kept inside a box ``half_width`` creature heights either way of where it
  rests on the floor (left and right, toward and away): it stops at the edge.

``people(key)`` gives the Source of a person (the kiosk's tracked bodies; a replay passes the
same simulated visitors).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from animesh.app.session.core import Session
from animesh.app.session.script import COMMANDS, INTEGER, LIST, NUMBER, STRING
from animesh.engine.clock import DEFAULT_DT
from animesh.engine.errors import UserError
from animesh.scenes.loaders import parse_bind
from animesh.systems import puppet
from animesh.systems.editing.log import EditLog
from animesh.systems.editing.take_ops import AddTake
from animesh.systems.retarget.chains import DEFAULT_UP, DEFAULT_VIEW
from animesh.systems.retarget.root_motion import MODES as ROOT_MOTION_MODES
from animesh.systems.takes import start_recording

HOME_GLIDE_SECONDS = 1.5  # a creature nobody drives any more eases back to its place in this

KIOSK_COMMANDS = {
    **COMMANDS,
    "join": {"performer": (STRING, True), "person": (STRING, True)},
    "cycle_part": {"performer": (STRING, True), "skip": (STRING, True)},
    "take_part": {"performer": (STRING, True), "pairs": (LIST, True), "body": (STRING, False)},
    "record_part": {"performer": (STRING, True)},
    "leave": {"performer": (STRING, True)},
    "keep_takes": {"count": (INTEGER, True)},
    "stage": {"root_motion": (STRING, True), "half_width": (NUMBER, True)},
}
TAKE_GAP = 0.5      # seconds between visitor takes on the timeline
KEEP_ENTRIES = 4000  # log entries kept in memory (the kiosk writes every one to its session log)


def creature_height(character) -> float:
    """The creature's rest height (its skin's, else its skeleton's; at least its width / 1.25,
    as the display sizes it): what the stage box is measured in."""
    sk = character.skin
    if sk is not None and sk.vertex_count:
        size = np.ptp(np.asarray(sk.rest_vertices, np.float64), axis=0)
    else:
        size = np.ptp(character.skeleton.rest_world()[0], axis=0)
    return float(max(size[1], size[0] / 1.25))


@dataclass
class Slot:
    """A performer on this creature: their source entity, the person it follows, the target
    chains they drive (empty while choosing), the joints those chains move (``claimed``, with
    every joint below them), the options they skipped, the body part they chose with."""

    se: int
    person: str
    chains: list[list[str]] = field(default_factory=list)
    claimed: set[int] = field(default_factory=set)
    skipped: list[str] = field(default_factory=list)
    body: str = ""


class KioskSession(Session):
    """A Session whose character several performers drive (see the module docstring).
    ``own_takes``: how many takes the creature came with (the rest are visitors')."""

    commands = KIOSK_COMMANDS

    def __init__(self, people, name: str = "", dt: float = DEFAULT_DT, on_entry=None) -> None:
        super().__init__(dt)
        self.name = name
        self.people = people
        self.performers: dict[str, Slot] = {}
        self.own_takes = 0
        self.on_entry = on_entry
        self._below: np.ndarray | None = None
        self._below_key = None
        self.stage_root_motion = "off"  # the performers' travel (the ``stage`` command)
        self.stage_half_width = 0.0

    def execute(self, do: str, args: dict | None = None, t: float | None = None) -> dict:
        entry = super().execute(do, args, t)
        if self.on_entry is not None:
            self.on_entry(self, entry)
        if len(self.entries) > KEEP_ENTRIES:
            del self.entries[: len(self.entries) - KEEP_ENTRIES // 2]
        return entry

    # ------------------------------------------------------------------ who holds what
    def below(self) -> np.ndarray:
        """(J, J) bool: ``below()[a, b]`` when joint b is a or hangs below a (cached per skeleton)."""
        sk = self.character.skeleton
        if self._below_key is not sk:
            n = sk.joint_count
            m = np.eye(n, dtype=bool)
            for j in range(n):  # depth-first order: a parent comes before its children
                p = int(sk.parent[j])
                if p >= 0:
                    m[:, j] |= m[:, p]
            self._below, self._below_key = m, sk
        return self._below

    def part_joints(self, joints) -> set[int]:
        """The joints ``joints`` move: themselves and every joint below them."""
        idx = list(joints)
        if not idx:
            return set()
        return set(np.nonzero(self.below()[idx].any(axis=0))[0].tolist())

    def claimed(self, but: str | None = None) -> set[int]:
        """Joints held by performers (other than ``but``)."""
        out: set[int] = set()
        for p, slot in self.performers.items():
            if p != but:
                out |= slot.claimed
        return out

    def slot(self, performer: str, what: str) -> Slot:
        s = self.performers.get(performer)
        if s is None:
            raise UserError(f"{what}: no performer {performer!r} on {self.name or 'this creature'}")
        return s

    def link_of(self, performer: str):
        s = self.performers.get(performer)
        return self.world.get("link", s.se) if s is not None else None

    def _store(self, character) -> list[str]:
        dropped = super()._store(character)
        for slot in self.performers.values():
            link = self.world.get("link", slot.se)
            if link is not None:
                dropped += puppet.bind_link_targets(link, character)
        return dropped

    # ------------------------------------------------------------------ commands
    def _do_join(self, performer: str, person: str) -> dict:
        self._need_character("join")
        if performer in self.performers:
            raise UserError(f"join: {performer!r} is here already")
        try:
            src = self.people(person)
        except KeyError:
            raise UserError(f"join: nobody is tracked as {person!r}") from None
        se = self.world.spawn(objects={"source": src})
        self.world.apply_commands()
        self.performers[performer] = Slot(se, person)
        return {"performer": performer, "source": getattr(src, "name", person)}

    def _do_cycle_part(self, performer: str, skip: str) -> dict:
        slot = self.slot(performer, "cycle_part")
        slot.skipped.append(skip)
        return {"skipped": len(slot.skipped)}

    def _do_take_part(self, performer: str, pairs: list, body: str | None = None) -> dict:
        ch = self._need_character("take_part")
        slot = self.slot(performer, "take_part")
        if not pairs or not all(isinstance(p, str) for p in pairs):
            raise UserError("take_part: pairs must be a non-empty list of \"SRC,..=TGT,..\" strings")
        parsed = [parse_bind(p) for p in pairs]
        src = self.world.get("source", slot.se)
        joints = []
        for s, t in parsed:
            for sk, names, side in ((src.topology.skeleton, s, "source"), (ch.skeleton, t, "target")):
                try:
                    idx = sk.chain(names)
                except (KeyError, ValueError) as e:
                    raise UserError(f"take_part: {side} chain {names[0]}..{names[-1]}: {e.args[0] if e.args else e}") \
                        from None
                if side == "target":
                    joints += [int(i) for i in idx]
        part = self.part_joints(joints)
        taken = part & self.claimed(but=performer)
        if taken:
            raise UserError(f"take_part: {ch.skeleton.names[min(taken)]} is another performer's")
        link = puppet.link_source(self.world, slot.se, self.ce, src, parsed, view=DEFAULT_VIEW, up=DEFAULT_UP)
        others = [self.link_of(p) for p in self.performers if p != performer]
        if self.stage_root_motion != "off" and not any(o is not None and o.root_motion for o in others):
            # the first performer walks the creature about, from where it is easing home
            self._walk(link, src, puppet.gliding_travel(self.world, self.ce))
        slot.chains = [list(t) for t in link.targets]
        slot.claimed = part
        slot.body = body or ""
        slot.skipped = []
        bound = [[f"{c.names[0]}..{c.names[-1]}", f"{t[0]}..{t[-1]}"] for c, t in zip(link.chains, link.targets)]
        return {"bound": bound, "joints": len(part)}

    def _do_stage(self, root_motion: str, half_width: float) -> dict:
        if root_motion not in ROOT_MOTION_MODES:
            raise UserError(f"stage: root_motion {root_motion!r}: use off, scale or copy")
        if not half_width >= 0:
            raise UserError(f"stage: half_width must be >= 0, got {half_width!r}")
        self.stage_root_motion, self.stage_half_width = root_motion, float(half_width)
        return {"root_motion": root_motion, "half_width": float(half_width)}

    def _do_record_part(self, performer: str) -> dict:
        slot = self.slot(performer, "record_part")
        if self.recording:
            raise UserError("record_part: a take is being recorded already")
        link = self.world.get("link", slot.se)
        if link is None or not len(link.rows):
            raise UserError(f"record_part: {performer} drives nothing yet")
        rec = start_recording(self.world, slot.se, self.next_tick)
        self.changes += 1
        return {"at": round(rec.start_time, 9), "chains": len(rec.chains)}

    def _do_leave(self, performer: str) -> dict:
        slot = self.slot(performer, "leave")
        rec = self.timeline.recording
        if rec is not None and rec.link_source == slot.se:
            raise UserError("leave: stop recording their take first")
        link = self.world.get("link", slot.se)
        walked = link is not None and link.root_motion is not None
        travel = link.root_motion.travel.copy() if walked else None
        self.world.despawn(slot.se)
        del self.performers[performer]
        out = {"released": [f"{t[0]}..{t[-1]}" for t in slot.chains]}
        heir = self._hand_travel_on(travel) if walked else None
        if heir is not None:
            out["travel_to"] = heir
        elif walked:  # nobody drives: it walks home rather than jumping there
            puppet.glide_home(self.world, self.ce, travel, HOME_GLIDE_SECONDS)
        return out

    def _hand_travel_on(self, travel: np.ndarray) -> str | None:
        """The performer who joined first among those still driving a part takes the creature's
        travel over from where it stands (no jump back); None when nobody drives."""
        for name, slot in self.performers.items():
            link = self.world.get("link", slot.se)
            if link is not None and len(link.rows):
                self._walk(link, self.world.get("source", slot.se), travel)
                return name
        return None

    def _walk(self, link, src, start=None) -> None:
        """The link's performer moves the creature by their travel (from ``start``), kept
        inside the stage box."""
        ch = self.character
        puppet.link_root_motion(self.world, link, ch, src, self.stage_root_motion, start=start)
        link.root_motion.box = np.array([1.0, np.inf, 1.0]) * self.stage_half_width * creature_height(ch)

    def _do_keep_takes(self, count: int) -> dict:
        self._not_recording("keep_takes")
        self._need_character("keep_takes")
        if self.performers:
            raise UserError("keep_takes: only while nobody performs")
        if count < 0:
            raise UserError(f"keep_takes: count must be >= 0, got {count}")
        ops = self.log.ops[: self.log.cursor]
        take_ops = [i for i, op in enumerate(ops) if isinstance(op, AddTake)]
        visits = take_ops[self.own_takes:]
        drop = set(visits[: max(len(visits) - count, 0)])
        own_end = max((t.start + t.duration for t in self.character.takes[: self.own_takes]), default=0.0)
        at = own_end + TAKE_GAP if own_end > 0 else 0.0
        kept = []
        for i, op in enumerate(ops):
            if i in drop:
                continue
            if i in visits:
                op = AddTake(name_=op.name_, part=op.part, start=at, duration=op.duration, layer=None,
                             tracks=op.tracks, chains=op.chains, root=op.root)
                at += float(op.duration) + TAKE_GAP
            kept.append(op)
        self.open_log(EditLog(self.log.base, kept))
        return {"takes": len(self.character.takes), "dropped": len(drop)}

