"""The studio's source and matching actions (mixed into :class:`app.studio.controller.Studio`):
connect a stream or a device, rank the pose through the viewport's camera, cycle, select,
release, flip y, bind chains by hand, the held pose (dwell) and the foot-pedal key that select;
and what the panels read: the candidates, what to highlight, the source's state."""
from __future__ import annotations

import numpy as np

from animesh.systems import match_system as ms
from animesh.systems.capture import capture_of
from animesh.systems.matching.ranking import bindable_pairs

# What the studio says when a clicked candidate has left the live ranking.
STALE_CANDIDATE = "that candidate is no longer among the best: match again or pick another"

PEDAL_HOLD_SECONDS = 0.6       # the pedal key held this long selects; a tap cycles
DWELL_STILL = 0.04             # a pose is held while no joint moves more than this share of its size


def chain_text(names) -> str:
    return ",".join(names)


class MatchActions:
    """Needs ``self.session``, ``self.command``, ``self.view``, ``self.character`` and the
    studio's matching settings (``extend``, ``flip_y``, ``top``, ``source_joints``,
    ``bind_*``, ``dwell_*``, ``_pedal_*``)."""

    @property
    def matching(self):
        return self.session.world.resource(ms.RESOURCE)

    def connect_stream(self, spec: str, loop: bool = True) -> dict:
        args = {"stream": spec, "loop": bool(loop), "root_motion": self.root_motion}
        entry = self.command("source", args)
        if entry["ok"]:
            self.source_args = args
        return entry

    def connect_device(self, route: str) -> dict:
        args = {"device": route, "root_motion": self.root_motion}
        entry = self.command("source", args)
        if entry["ok"] or self.source_args is None:
            self.source_args = args
        return entry

    def reconnect(self) -> dict | None:
        if self.source_args is None:
            self.message, self.message_ok = "reconnect: no source was connected yet", False
            return None
        return self.command("source", dict(self.source_args))

    def match(self) -> dict:
        """Rank the performer's pose through this viewport's camera (and keep ranking)."""
        args = {"view": self.view.view(), "top": int(self.top), "extend": bool(self.extend)}
        if self.source_joints:
            args["source_joints"] = list(self.source_joints)
        return self.command("match", args)

    def view_changed(self) -> None:
        """The camera came to rest: matching, if on, ranks through the new camera."""
        st = self.matching
        if st is not None and st.active:
            self.match()

    def cycle(self, by: int = 1) -> dict | None:
        """The next (``by`` > 0) or previous candidate in the list as it is shown (the live
        ranking's own order moves under it); a ``cycle`` command to wherever the live ranking
        holds that candidate now."""
        st = self.matching
        live = [repr(m.key()) for m in st.matches] if st is not None else []
        order = [k for k in self.shown.keys() if k in live]
        if not order:
            return self.command("cycle", {"by": int(by)})
        cur = live[st.cursor] if st.cursor < len(live) else None
        i = order.index(cur) if cur in order else (-1 if by > 0 else 0)
        return self.cycle_to_key(order[(i + int(by)) % len(order)])

    def cycle_to(self, k: int) -> dict | None:
        st = self.matching
        if st is None or not st.matches:
            return self.command("cycle", {"by": 1})
        return self.command("cycle", {"by": int(k) - st.cursor}) if k != st.cursor else None

    def cycle_to_key(self, key: str) -> dict | None:
        """Move the cursor to the candidate whose ``key`` (as :meth:`candidates` gives it) a
        person clicked, wherever the live ranking has moved it since."""
        st = self.matching
        keys = [repr(m.key()) for m in st.matches] if st is not None else []
        if key not in keys:
            self.message = STALE_CANDIDATE
            self.message_ok = False
            return None
        k = keys.index(key)
        if k == st.cursor:
            self.message, self.message_ok = f"candidate {self._shown_number(key)} is under the cursor", True
            return None
        return self.cycle_to(k)

    def _shown_number(self, key: str) -> int:
        keys = self.shown.keys()
        return keys.index(key) + 1 if key in keys else 0

    def select(self) -> dict:
        """Bind the candidate under the cursor (with flip y: as a ``bind`` of its chains)."""
        st = self.matching
        if self.flip_y and st is not None and st.current is not None and self.character is not None:
            pairs = bindable_pairs(st.selection_chains(st.current, "extend" if self.extend else "stop"),
                                   self.character.skeleton)
            return self.command("bind", {"pairs": [f"{chain_text(s)}={chain_text(t)}" for s, t in pairs],
                                         "flip_y": True})
        args = {"extend": bool(self.extend)}
        if st is not None and st.matches:
            args["candidate"] = int(st.cursor)
        return self.command("select", args)

    def release(self) -> dict:
        return self.command("release")

    def set_root_motion(self, mode: str) -> dict:
        """off, scale or copy: the performer's travel moves the character (the live link at once),
        stored in the project."""
        entry = self.command("root_motion", {"mode": mode})
        if entry["ok"]:
            self.root_motion = mode
            if self.source_args is not None:
                self.source_args = dict(self.source_args, root_motion=mode)
        return entry

    def follow_symmetric(self, part: str | None) -> dict | None:
        """The chains symmetric to the live chain through ``part`` (the selected joint) follow
        it, copy k ``k × symmetry_phase`` seconds behind."""
        if not part:
            self.message, self.message_ok = "symmetry: select a joint of a live bound chain first", False
            return None
        return self.command("symmetry", {"part": part, "phase": float(self.symmetry_phase)})

    def set_flip_y(self, on: bool) -> dict | None:
        """Flip y; a live link is bound again with the new basis."""
        self.flip_y = bool(on)
        link = self.session.link
        if link is None or not any(link.targets):
            return None
        pairs = [f"{chain_text(c.names)}={chain_text(t)}" for c, t in zip(link.chains, link.targets) if t]
        return self.command("bind", {"pairs": pairs, "flip_y": self.flip_y})

    def pick_bind_source(self, names: list[str]) -> None:
        self.bind_source = list(names)
        self._pair_up()

    def pick_bind_target(self, names: list[str]) -> None:
        self.bind_target = list(names)
        self._pair_up()

    def _pair_up(self) -> None:
        if self.bind_source and self.bind_target:
            self.bind_pairs.append(f"{chain_text(self.bind_source)}={chain_text(self.bind_target)}")
            self.message, self.message_ok = f"pair: {self.bind_source[0]}.. = {self.bind_target[0]}..", True
            self.bind_source = self.bind_target = None

    def bind_now(self) -> dict | None:
        if not self.bind_pairs:
            self.message = "bind: click a source chain in the performer inset, then a target chain"
            self.message_ok = False
            return None
        entry = self.command("bind", {"pairs": list(self.bind_pairs), "flip_y": bool(self.flip_y)})
        if entry["ok"]:
            self.bind_pairs.clear()
        return entry

    # ------------------------------------------------------------------ the held pose and the pedal
    def source_pose(self) -> np.ndarray | None:
        """(J, 3) world positions of the newest source frame, or None."""
        se = self.session.se
        cap = capture_of(self.session.world, se) if se is not None else None
        if cap is None or cap.latest is None:
            return None
        wp = np.array(cap.world_pos, np.float64)
        return wp if np.all(np.isfinite(wp)) else None

    def _check_dwell(self) -> None:
        st = self.matching
        if not self.dwell_on or st is None or not st.active or st.current is None:
            self._dwell_key = None
            return
        pose = self.source_pose()
        now = self.session.time
        key = st.current.key()
        if pose is None:
            return
        size = float(np.ptp(pose, axis=0).max()) or 1.0
        moved = (self._dwell_pose is None or self._dwell_pose.shape != pose.shape
                 or float(np.abs(pose - self._dwell_pose).max()) > DWELL_STILL * size)
        if key != self._dwell_key or moved:
            self._dwell_key, self._dwell_pose, self._dwell_since = key, pose, now
            return
        if now - self._dwell_since >= self.dwell_seconds:
            self._dwell_key = None
            self.select()

    @property
    def dwell_progress(self) -> float:
        if self._dwell_key is None or not self.dwell_on:
            return 0.0
        return float(np.clip((self.session.time - self._dwell_since) / max(self.dwell_seconds, 1e-6), 0.0, 1.0))

    def pedal_down(self, now: float) -> None:
        if self._pedal_down is None:
            self._pedal_down, self._pedal_fired = now, False

    def pedal_poll(self, now: float) -> None:
        """While the pedal is held: select once it has been held PEDAL_HOLD_SECONDS."""
        if self._pedal_down is not None and not self._pedal_fired and now - self._pedal_down >= PEDAL_HOLD_SECONDS:
            self._pedal_fired = True
            self.select()

    def pedal_up(self, now: float) -> None:
        """A tap cycles to the next candidate (a hold has already selected)."""
        if self._pedal_down is None:
            return
        self.pedal_poll(now)
        if not self._pedal_fired:
            self.cycle(1)
        self._pedal_down = None


    # ------------------------------------------------------------------ reading for the panels
    def candidates(self) -> list[dict]:
        st = self.matching
        ch = self.character
        if st is None or ch is None or st.ranking is None:
            return []
        tn = ch.skeleton.names
        src = st.ranking.source
        sn = st.source_names or []
        out = []
        par = ch.skeleton.parent
        for m in st.matches:
            targets = [[tn[j] for j in m.candidate.branches[t].joints] for _, t in m.pairs]
            # a branch that runs up the skeleton (towards the root) cannot be bound as a chain
            down = all(par[b] == a for _, t in m.pairs for a, b in zip(m.candidate.branches[t].joints[:-1],
                                                                         m.candidate.branches[t].joints[1:]))
            sources = [[sn[j] for j in src.branches[i].joints] for i, _ in m.pairs] if src is not None else []
            out.append({"rank": m.rank, "score": round(float(m.score), 4), "level": int(m.level), "root": tn[m.root],
                        "targets": targets, "sources": sources, "key": repr(m.key()), "bindable": bool(down),
                        "runner_up": m.runner_up})
        return out

    def highlight(self) -> list[int]:
        """Character joints to highlight: the candidate under the cursor while matching, the
        chains bound live after a selection."""
        st = self.matching
        ch = self.character
        if ch is None:
            return []
        if st is not None and st.active:
            cur = st.current
            if cur is None:
                return []
            return sorted({int(j) for _, t in cur.pairs for j in cur.candidate.branches[t].joints})
        link = self.session.link
        if link is None:
            return []
        sk = ch.skeleton
        names = set(sk.names)
        return sorted({sk.index(n) for t in link.targets for n in t if n in names})

    def source_highlight(self) -> list[int]:
        """Source joints of the branches the shown candidate pairs (or the chains bound live)."""
        st = self.matching
        src = self.session.source
        if src is None:
            return []
        if st is not None and st.active and st.current is not None and st.ranking is not None \
                and st.ranking.source is not None:
            return sorted({int(j) for i, _ in st.current.pairs for j in st.ranking.source.branches[i].joints})
        link = self.session.link
        if link is None:
            return []
        sk = src.topology.skeleton
        return sorted({sk.index(n) for c, t in zip(link.chains, link.targets) if t for n in c.names})

    def source_status(self) -> dict:
        src = self.session.source
        if src is None:
            return {"route": None, "state": "none", "reason": "no source"}
        st = src.status
        route = (self.source_args or {}).get("device") or (self.source_args or {}).get("stream") or src.name
        return {"route": route, "state": st.state, "reason": st.reason, "frames": int(st.frames),
                "dropped": int(st.dropped), "faults": int(st.faults), "last_fault": st.last_fault}

