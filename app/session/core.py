"""A session: one running World and the commands that change it (DESIGN §2 "Session").

Every user action is a command applied between ticks — :meth:`Session.execute` with a name
and its arguments (see app.session.script.COMMANDS) — and appended to the session log with the
tick it ran before and its result or its one-line error. A command that cannot apply (an
unknown part, select with no candidates, an edit on a missing bone) is logged and the session
goes on. The edit log's current Character is the truth; the World is its projection, rebuilt
by :meth:`Session.project` after every edit, undo and redo (docs/DESIGN.md §8).
"""
from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path

import numpy as np

from animesh.app.export import export_character
from animesh.app.session.script import COMMANDS, check_command
from animesh.components.character import Character
from animesh.devices.clip_source import ClipSource
from animesh.devices.routes import open_engine_source
from animesh.engine.clock import DEFAULT_DT
from animesh.engine.clock import MAX_FRAME_DELTA as MAX_CATCH_UP
from animesh.engine.errors import UserError
from animesh.scenes.loaders import load_stream, load_target, parse_bind
from animesh.scenes.project import open_project, save_project
from animesh.systems import match_system as ms
from animesh.systems import puppet
from animesh.systems.build import build_world
from animesh.systems.editing.log import EditLog, op_from_json
from animesh.systems.editing.shape_ops import AddShape
from animesh.systems.editing.take_ops import AddTake
from animesh.systems.editing.part_ops import empty_character
from animesh.systems.layout import spawn_character, store_character
from animesh.systems.retarget.root_motion import MODES as ROOT_MOTION_MODES
from animesh.systems.takes import start_recording, stop_recording, take_data


def _chain_text(names) -> str:
    return f"{names[0]}..{names[-1]}"


def take_op(data, name: str | None = None) -> AddTake:
    """The op that adds a recorded take (systems.takes.TakeData) to the character."""
    return AddTake(name_=name, part=data.chains[0].target_joints[0], start=data.start, duration=data.duration,
                   layer=None, tracks=data.tracks, chains=data.chains, root=data.root)


class Session:
    """One World with a character (entity ``ce``), at most one source (entity ``se``) and the
    edit log of the character. ``dt`` is the fixed tick. ``entries`` is the session log.
    ``commands`` is the table :meth:`execute` checks against; a subclass that adds commands
    (``_do_<name>`` methods) extends it."""

    commands: dict = COMMANDS

    def __init__(self, dt: float = DEFAULT_DT) -> None:
        self.world, self.loop, _, _ = build_world(dt=dt, with_skin=True, matching=True)
        self.timeline = self.world.resource(puppet.TIMELINE)
        self.dt = dt
        self.ce: int | None = None
        self.se: int | None = None
        self.log: EditLog | None = None
        self.entries: list[dict] = []
        self.changes = 0          # counts every change worth an autosave
        self.extend = False
        # The source's root motion: None is the default for a live link's chains (scale, as
        # replay's), else off, scale or copy; a take records the travel it shows.
        self.root_motion: str | None = None
        self._ticks = 0           # ticks simulated so far
        self._digest = hashlib.sha256()
        self.tick_seconds = 0.0   # wall time spent simulating ticks (commands not included)

    # ------------------------------------------------------------------ state
    @property
    def character(self) -> Character | None:
        return self.log.current if self.log is not None else None

    @property
    def next_tick(self) -> int:
        """The tick a command given now runs before."""
        return self._ticks

    @property
    def time(self) -> float:
        """Session time of the next tick (seconds)."""
        return self._ticks * self.dt

    @property
    def source(self):
        return self.world.get("source", self.se) if self.se is not None else None

    @property
    def link(self):
        return self.world.get("link", self.se) if self.se is not None else None

    @property
    def recording(self) -> bool:
        return self.timeline.recording is not None

    def poses_sha256(self) -> str:
        """sha256 over every tick's world positions and rotations of the character (float64)."""
        return self._digest.hexdigest()

    # ------------------------------------------------------------------ ticking
    def _ticked(self) -> None:
        """After every tick, however it was run: the count and the poses' digest."""
        self._ticks += 1
        if self.ce is not None:
            joints = self.world.table("joints")
            rows = joints.rows(self.ce)
            self._digest.update(joints.columns["world_pos"][rows].tobytes())
            self._digest.update(joints.columns["world_rot"][rows].tobytes())

    def step(self, draw: bool = False) -> None:
        """Simulate one tick (the first call simulates tick 0); ``draw`` also skins for a picture.
        The scripted path: one tick, never skipping."""
        t0 = time.perf_counter()
        self.loop.frame(0.0 if self._ticks == 0 else self.dt, draw=draw, after_step=self._ticked)
        self.tick_seconds += time.perf_counter() - t0

    def frame_end(self, wall_delta: float) -> float:
        """The session time the last tick of :meth:`frame` (``wall_delta``) would reach, without
        running it (what a simulated device is fed up to before the frame)."""
        if self._ticks == 0:
            return 0.0
        return (self.loop.clock.tick + self.loop.clock.due(max(float(wall_delta), 0.0))) * self.dt

    def frame(self, wall_delta: float, draw: bool = False, after_tick=None) -> int:
        """Advance by ``wall_delta`` seconds of wall time under the engine's one pacing policy
        (engine.clock.FixedClock): the ticks due run, at most ``MAX_CATCH_UP`` seconds of them;
        a longer frame (a stall, a
        paused process) skips the rest of its time, which is counted in telemetry
        (``ticks_dropped``; ``clock.dropped_time`` in seconds) and which ingest re-anchors every
        live source across (systems.capture). Returns the ticks run. The first frame runs tick 0.
        What a window, a kiosk, a demo and a live session call each frame; ``step`` is the
        scripted path. ``after_tick()`` runs between ticks (a command due then); returning
        True ends the frame there."""
        t0 = time.perf_counter()
        before = self._ticks
        if after_tick is None:
            hook = self._ticked
        else:
            def hook():
                self._ticked()
                return after_tick()
        self.loop.frame(0.0 if before == 0 else max(float(wall_delta), 0.0), draw=draw, after_step=hook)
        self.tick_seconds += time.perf_counter() - t0
        return self._ticks - before

    # ------------------------------------------------------------------ commands
    def execute(self, do: str, args: dict | None = None, t: float | None = None) -> dict:
        """Apply one command now (before the next tick); returns its log entry:
        ``{"tick", "t", "do", ...args, "ok", "result" | "error"}``."""
        args = dict(args or {})
        entry = {"tick": self.next_tick, "t": round(self.time if t is None else t, 9), "do": do, **args}
        try:
            check_command(do, args, commands=self.commands)
            result = getattr(self, "_do_" + do)(**args) if do != "edit" else self._do_edit(args)
            self.world.apply_commands()
            entry.update(ok=True, result=result or {})
        except UserError as e:
            entry.update(ok=False, error=str(e))
        self.entries.append(entry)
        return entry

    def _need_character(self, what: str) -> Character:
        if self.character is None:
            raise UserError(f"{what}: load a character first")
        return self.character

    def _need_link(self, what: str):
        link = self.link
        if link is None or not len(link.rows):
            raise UserError(f"{what}: nothing is bound live (select a match or bind chains first)")
        return link

    def _not_recording(self, what: str) -> None:
        if self.recording:
            raise UserError(f"{what}: stop recording first")

    def project(self) -> list[str]:
        """The one step from the document to the World (docs/DESIGN.md §8, "Truth"): the edit
        log's current Character is stored into the tables and every live link re-bound to it;
        the match target follows it by value when the match system next ranks. Returns one line
        per live chain the edit broke."""
        return self._store(self.log.current)

    def _store(self, character: Character) -> list[str]:
        """Write the (edited) character into the World and bind the live link to it again
        (what :meth:`project` does; a subclass with more links re-binds those too)."""
        store_character(self.world, self.ce, character)
        self.world.apply_commands()
        self.changes += 1
        link = self.link
        return puppet.bind_link_targets(link, character) if link is not None else []

    def _edit(self, op) -> dict:
        self._not_recording(op.name)
        if self.character is None and op.name == "sketch":
            return self._first_sketch(op)
        ch = self._need_character(op.name)
        new = self.log.apply(op)
        dropped = self.project()
        out = {"joints": new.skeleton.joint_count, "shapes": [s[0] for s in new.shapes()],
               "chains": len(new.chains), "takes": len(new.takes)}
        if new.skeleton.joint_count != ch.skeleton.joint_count:
            out["joints_before"] = ch.skeleton.joint_count
        if dropped:
            out["live_chains_dropped"] = dropped
        return out

    def _first_sketch(self, op) -> dict:
        """``sketch`` with nothing loaded: the stroke is the first part of a new character, which
        is then what the session has loaded (the edit log starts after it)."""
        new = EditLog(empty_character()).apply(op)
        self.open_log(EditLog(new))
        return {"joints": new.skeleton.joint_count, "shapes": [s[0] for s in new.shapes()],
                "chains": 0, "takes": 0, "new_character": new.name}

    def _do_load(self, target: str) -> dict:
        self._not_recording("load")
        if str(target).lower().endswith(".animesh"):
            if not os.path.isfile(target):
                raise UserError(f"{target}: no such project file")
            character, log = open_project(target)
        else:
            character = load_target(target)
            log = EditLog(character)
        self.open_log(log)
        return {"character": character.name, "joints": character.skeleton.joint_count,
                "vertices": character.skin.vertex_count if character.skin is not None else 0,
                "takes": len(character.takes), "shapes": [s[0] for s in character.shapes()]}

    def open_log(self, log: EditLog) -> None:
        """Make ``log.current`` the session's character (a new one replaces the old; live links
        and matching end with it)."""
        if self.se is not None:
            self.world.objects.get("link", {}).pop(self.se, None)
        ms.stop_matching(self.world)
        self.world.resources.pop(ms.RESOURCE, None)
        self.log = log
        if self.ce is None:
            self.ce = spawn_character(self.world, log.current)
        else:
            store_character(self.world, self.ce, log.current)
        self.world.apply_commands()
        self.changes += 1

    def _do_add(self, target: str, part: str | None = None, **kw) -> dict:
        prefix = kw.get("as") or (Path(target).stem if os.path.exists(target) else str(target)) + "_"
        shape = load_target(target)
        return self._edit(AddShape(source=str(target), part=part, prefix=prefix, shape=shape))

    def _do_source(self, stream: str | None = None, device: str | None = None, loop: bool = False,
                   listen: str = "127.0.0.1", port: int | None = None, root_motion: str | None = None) -> dict:
        self._not_recording("source")
        if root_motion is not None and root_motion not in ROOT_MOTION_MODES:
            raise UserError(f"source: root_motion {root_motion!r}: use off, scale or copy")
        if root_motion is not None:  # else the session's setting stands (root_motion command)
            self.root_motion = root_motion
        if stream is not None:
            clip = load_stream(stream)
            src = ClipSource(clip, loop=loop, start=self.time, lookahead=True)
            src.open()
        else:
            src = open_engine_source(device, port=port, listen=listen, what="source")
        self.attach_source(src)
        topo = src.topology
        return {"source": getattr(src, "name", str(stream or device)), "joints": topo.skeleton.joint_count,
                "kind": topo.kind, "seconds": round(clip.duration, 6) if stream is not None else None}

    def attach_source(self, src) -> int:
        """Make the opened Source ``src`` the session's source (closing the one it had; its live
        link and matching end with it). Returns the source entity."""
        self._not_recording("source")
        old = self.source
        if old is not None:
            old.close()
            self.world.despawn(self.se)
        ms.stop_matching(self.world)
        self.world.resources.pop(ms.RESOURCE, None)
        self.se = self.world.spawn(objects={"source": src})
        self.world.apply_commands()
        return self.se

    def _do_match(self, view=None, source_joints=None, extend: bool = False, top: int = 8,
                  mirror: bool | None = None) -> dict:
        self._need_character("match")
        if self.source is None:
            raise UserError("match: no source (give one with \"source\" first)")
        self.extend = bool(extend)
        state = ms.start_matching(self.world, self.se, self.ce, view=view, top=int(top),
                                  source_joints=source_joints, mirror=mirror)
        ms.match(self.world)  # rank the newest frame now, so select can follow at once
        return self._ranking(state)

    def _ranking(self, state) -> dict:
        r = state.ranking
        if r is None:
            return {"candidates": 0, "note": "no frame from the source yet: the match system ranks each frame"}
        tn = self.character.skeleton.names
        sn = self.source.topology.skeleton.names
        top = [{"rank": m.rank, "score": round(m.score, 6), "level": m.level, "root": tn[m.root],
                "pairs": [[_chain_text([sn[j] for j in r.source.branches[i].joints]),
                           _chain_text([tn[j] for j in m.candidate.branches[c].joints])] for i, c in m.pairs]}
               for m in state.matches]
        return {"candidates": len(state.matches), "cursor": state.cursor, "top": top, "notes": list(r.notes)}

    def _matching(self, what: str):
        state = self.world.resource(ms.RESOURCE)
        if state is None:
            raise UserError(f"{what}: matching is not on (give \"match\" first)")
        return state

    def _do_cycle(self, by: int = 1) -> dict:
        state = self._matching("cycle")
        if not state.matches:
            raise UserError("cycle: no candidates to cycle through")
        ms.cycle(self.world, int(by))
        return {"cursor": state.cursor, "rank": state.current.rank if state.current else None}

    def _do_select(self, candidate: int | None = None, extend: bool | None = None) -> dict:
        self._not_recording("select")
        state = self._matching("select")
        if not state.matches:
            raise UserError("select: no candidates (the source's pose matched nothing yet)")
        if candidate is not None:
            if not 0 <= candidate < len(state.matches):
                raise UserError(f"select: candidate {candidate} is outside 0..{len(state.matches) - 1}")
            state.cursor = int(candidate)
        strategy = "extend" if (self.extend if extend is None else extend) else "stop"
        link = ms.select(self.world, strategy)
        self._root_motion(link)
        return {"rank": state.current.rank, "bound": [[_chain_text(s.names), _chain_text(t)]
                                                      for s, t in zip(link.chains, link.targets)]}

    def _do_bind(self, pairs: list, flip_y: bool = False) -> dict:
        self._not_recording("bind")
        ch = self._need_character("bind")
        if self.source is None:
            raise UserError("bind: no source (give one with \"source\" first)")
        parsed = [parse_bind(p) for p in pairs]
        src_sk = self.source.topology.skeleton
        for s, t in parsed:
            for sk, names, side in ((src_sk, s, "source"), (ch.skeleton, t, "target")):
                try:
                    sk.chain(names)
                except (KeyError, ValueError) as e:
                    raise UserError(f"bind: {side} chain {_chain_text(names)}: {e.args[0] if e.args else e}") from None
        ms.stop_matching(self.world)
        link = puppet.link_source(self.world, self.se, self.ce, self.source, parsed, flip_y=flip_y)
        self._root_motion(link)
        return {"bound": [[_chain_text(s.names), _chain_text(t)] for s, t in zip(link.chains, link.targets)]}

    def _root_motion(self, link) -> None:
        """The source's root-motion setting on a new link, stored in the project."""
        setting = puppet.link_root_motion(self.world, link, self.character, self.source, self.root_motion)
        self.character.meta = dict(self.character.meta, session_root_motion=setting or {"mode": "off"})

    def _do_root_motion(self, mode: str) -> dict:
        """The source's root motion from now on: the live link (if any) takes it at once, and the
        next source, bind or select keeps it."""
        self._not_recording("root_motion")
        if mode not in ROOT_MOTION_MODES:
            raise UserError(f"root_motion: mode {mode!r}: use off, scale or copy")
        self.root_motion = mode
        link = self.link
        if link is not None and self.source is not None:
            self._root_motion(link)
        elif self.character is not None:
            self.character.meta = dict(self.character.meta, session_root_motion={"mode": mode})
        return {"mode": mode, "live": link is not None}

    def _do_symmetry(self, part: str, phase: float = 0.0) -> dict:
        self._not_recording("symmetry")
        link = self._need_link("symmetry")
        return {"following": puppet.follow_symmetric_live(link, self.character, part, float(phase))}

    def _do_release(self, part: str | None = None) -> dict:
        self._not_recording("release")
        link = self._need_link("release")
        if part is None:
            released = [_chain_text(t) for t in link.targets if t]
            self.world.objects["link"].pop(self.se)
            return {"released": released}
        hit = [k for k, t in enumerate(link.targets) if part in t]
        if not hit:
            raise UserError(f"release: no live chain runs through {part!r}")
        released = [_chain_text(link.targets[k]) for k in hit]
        for k in hit:
            link.targets[k] = []
        puppet.bind_link_targets(link, self.character)
        return {"released": released}

    def _do_record_start(self) -> dict:
        self._need_link("record_start")
        rec = start_recording(self.world, self.se, self.next_tick)
        self.changes += 1
        live = [k for k in rec.chains if not isinstance(k, tuple)]  # symmetric copies are recorded too
        return {"at": round(rec.start_time, 9), "chains": [_chain_text(self.link.targets[k]) for k in live]}

    def _do_record_stop(self) -> dict:
        data = stop_recording(self.world)
        if data is None:
            raise UserError("record_stop: no tick was recorded")
        op = take_op(data)
        out = self._edit(op)
        take = self.character.takes[-1]
        return {"take": take.name, "part": take.part, "start": round(take.start, 9),
                "duration": round(take.duration, 9), "frames": int(len(data.tracks[0].times)), **out}

    def partial_take_log(self) -> EditLog:
        """The edit log with the take being recorded added as if it stopped now (autosave)."""
        rec = self.timeline.recording
        data = take_data(self.world, rec) if rec is not None else None
        if data is None:
            return self.log
        tmp = EditLog(self.log.base, self.log.ops[: self.log.cursor], current=self.log.current)
        tmp.apply(take_op(data, name=f"take {len(self.character.takes) + 1} (recovered)"))
        return tmp

    def _do_play(self) -> dict:
        self.timeline.play(self.next_tick)
        return {"playhead": round(self.timeline.at_tick(self.next_tick), 9)}

    def _do_pause(self) -> dict:
        self.timeline.pause(self.next_tick)
        return {"playhead": round(self.timeline.at_tick(self.next_tick), 9)}

    def _do_seek(self, t_timeline: float) -> dict:
        self.timeline.seek(float(t_timeline), self.next_tick)
        return {"playhead": round(float(t_timeline), 9)}

    def _do_loop(self, on: bool) -> dict:
        self.timeline.loop = bool(on)
        return {"loop": bool(on), "end": round(self.character.timeline_end() if self.character else 0.0, 9)}

    def _do_edit(self, args: dict) -> dict:
        return self._edit(op_from_json(args))

    def _do_undo(self) -> dict:
        self._not_recording("undo")
        self._need_character("undo")
        name = self.log.ops[self.log.cursor - 1].name if self.log.cursor else None
        self.log.undo()
        dropped = self.project()
        return {"undid": name, "cursor": self.log.cursor, **({"live_chains_dropped": dropped} if dropped else {})}

    def _do_redo(self) -> dict:
        self._not_recording("redo")
        self._need_character("redo")
        self.log.redo()
        dropped = self.project()
        return {"redid": self.log.ops[self.log.cursor - 1].name, "cursor": self.log.cursor,
                **({"live_chains_dropped": dropped} if dropped else {})}

    def _do_save(self, path: str) -> dict:
        self._need_character("save")
        if not str(path).endswith(".animesh"):
            raise UserError(f"save {path}: a project file ends with .animesh")
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise UserError(f"save {path}: folder {folder} does not exist")
        try:
            save_project(path, self.character, self.log)
        except OSError as e:
            raise UserError(f"save {path}: {e.strerror or e}") from None
        return {"path": str(path), "bytes": os.path.getsize(path)}

    def _do_export(self, path: str, fps: float = 30.0, duration: float | None = None) -> dict:
        ch = self._need_character("export")
        info = export_character(path, ch, fps=float(fps), duration=duration)
        return {k: info[k] for k in ("keys", "joints") if k in info} | {"path": str(path)}

    def _do_end(self) -> dict:
        return {"ticks": self.next_tick}

    def close(self) -> None:
        src = self.source
        if src is not None:
            src.close()


def pose_rows(session: Session) -> tuple[np.ndarray, np.ndarray]:
    """Copies of the character's world positions (J, 3) and rotations (J, 4) at the last tick."""
    joints = session.world.table("joints")
    rows = joints.rows(session.ce)
    return joints.columns["world_pos"][rows].copy(), joints.columns["world_rot"][rows].copy()
