"""Pose to choose, without a button: a performer's body parts are matched against their
creature (systems.match_system, one LiveMatch per allowed body part), the best option the
config allows and no other performer holds is highlighted, holding still for the dwell time
selects it (or, for a child who cannot keep still, keeping the same part highlighted for the
steady time), and the cycle gesture skips it.

An :class:`Option` is one ranked match of one body part: its key (stable while the pose keeps
matching it), score, the target joints it would move and the chain pairs a selection binds.
:class:`Chooser` turns each new frame of the performer into what the kiosk shows (the
highlighted option, the dwell ring's progress) and, at most once per frame, what it does:
``("cycle", option)`` or ``("select", option)``.
"""
from __future__ import annotations

import fnmatch
from dataclasses import dataclass

from animesh.app.kiosk.bodies import Gesture, Stillness, metres
from animesh.engine.errors import UserError
from animesh.systems import match_system as ms
from animesh.systems.capture import ensure_capture
from animesh.systems.matching.ranking import bindable_pairs
from animesh.systems.matching.views import needs_mirror

TOP = 64  # matches materialised per body part (filtered by the config and the other performers)
HYSTERESIS = 0.05  # the highlighted option stays while its score is this close to the best
SMOOTHING = 0.15   # each 1/30 s a frame's score moves the smoothed score this share of the way
SMOOTHING_STEP = 1.0 / 30.0  # (a sensor at another rate, or late frames, settle in the same time)
FRESH = 0.3       # seconds without a new frame after which the dwell stops counting
DWELLED = 0.5     # a part the ring filled this far for is what a cycle gesture skips ...
RECENT = 3.0      # ... for this many seconds


def smoothing_share(seconds: float) -> float:
    """The share of the way a frame ``seconds`` after the one before moves a smoothed score:
    SMOOTHING per SMOOTHING_STEP, compounded, so n frames 1/n apart move it as one would."""
    return 1.0 - (1.0 - SMOOTHING) ** (max(float(seconds), 0.0) / SMOOTHING_STEP)


@dataclass
class Option:
    """A part the performer may take: ``body`` (their body part), ``key``, ``score`` (smoothed),
    ``joints``
    (target joints the part moves, everything below included), ``tips`` (joint names for
    logs), ``pairs`` (bind strings ``SRC,..=TGT,..``)."""

    body: str
    key: str
    score: float
    joints: set[int]
    tips: list[str]
    pairs: list[str]
    sources: list[int] = None  # the device joints the pairs bind (what must hold still)


class Chooser:
    """Choosing for ``performer`` on ``stage`` (a KioskSession): ``drive`` maps each body part
    to the joint name patterns it may drive; ``person`` is their Person (its BodyMap);
    ``dwell``, ``still``, ``gesture``, ``step``, ``steady`` as in the config (``steady`` 0: only
    holding still selects); ``extend`` binds to a leaf."""

    def __init__(self, stage, performer: str, person, drive: dict, dwell: float, still: float, gesture: str,
                 step: float, extend: bool = False, steady: float = 0.0) -> None:
        self.stage, self.performer, self.person = stage, performer, person
        self.drive = {b: pats for b, pats in drive.items() if b in person.bmap.parts}
        if not self.drive:
            raise UserError(f"{stage.name}: none of the body parts {', '.join(drive)} can be seen by "
                            f"{person.key} (it offers {', '.join(person.bmap.parts)})")
        self.dwell = float(dwell)
        self.steady = float(steady)
        self.strategy = "extend" if extend else "stop"
        slot = stage.slot(performer, "choose")
        self.se = slot.se
        topo = person.topology
        mirror = needs_mirror(topo.forward, None)
        # No runner-ups: an option is a sub-tree (its key), so the same branches paired another
        # way would be the same option, ranked for nothing every frame.
        self.states = {b: ms.LiveMatch(stage.world, slot.se, stage.ce, top=TOP, source_joints=person.bmap.parts[b],
                                       mirror=mirror, runner_ups=False) for b in self.drive}
        for b, state in self.states.items():
            # Two arms (or two legs) are a chain: root it where the body has its root, not at
            # whichever elbow is nearest the centre this frame.
            state.source_root = person.bmap.parts[b][0] if b != "all" else None
        joints = sorted({j for b in self.drive for j in person.bmap.part_joints(b)})
        # Stillness is judged on the joints the highlighted part would bind (see update),
        # relative to the pelvis, so a swaying child still holds still.
        self.still = Stillness(joints, still, root=person.bmap.root, horizon=self.dwell + 0.5)
        self._source_index = {n: i for i, n in enumerate(person.bmap.names)}
        self.gesture = Gesture(person.bmap, gesture, step)
        self.tap = ensure_capture(stage.world, slot.se)  # the newest frame ingest captured
        self.options: list[Option] = []
        self.current: Option | None = None
        self.progress = 0.0
        self._ranked_frames = -1
        self._fresh_at = -1e9
        self._dwelled: tuple | None = None
        self._steady: tuple | None = None  # (key of the highlighted option, since when it is)
        self._patterns: dict[tuple, bool] = {}
        self._known: dict[str, Option | None] = {}   # every option seen: key → Option (None: not allowed)
        self._smooth: dict[str, float] = {}          # key → smoothed score

    def _allowed(self, body: str, names: list[str]) -> bool:
        pats = self.drive[body]
        key = (body, tuple(names))
        ok = self._patterns.get(key)
        if ok is None:
            ok = all(any(fnmatch.fnmatchcase(n, p) for p in pats) for n in names)
            if len(self._patterns) < 4096:
                self._patterns[key] = ok
        return ok

    def _rank(self, share: float = SMOOTHING) -> None:
        """Rank the newest frame for every body part; the options are what the config allows
        and nobody else holds, by their score smoothed over the last frames (each moves the
        smoothed score ``share`` of the way: SMOOTHING per 1/30 s since the frame before): a
        child's pose matches near-equal parts (a left and a right arm) by turns as the sensor
        jitters, and a highlight that flickered could never be held for the dwell."""
        stage = self.stage
        names = stage.character.skeleton.names
        held = stage.claimed(but=self.performer)
        skipped = set(stage.performers[self.performer].skipped)
        fresh: dict[str, float] = {}
        for body, state in self.states.items():
            if ms.rank_newest(stage.world, state) is None:
                continue
            for m in state.matches:
                tips = sorted({names[m.candidate.branches[t].tip] for _, t in m.pairs})
                key = f"{body}:{m.level}:{names[m.root]}:" + ",".join(tips)
                if key in fresh:
                    continue
                fresh[key] = float(m.score)
                if key in self._known:
                    continue
                branch_joints = [j for _, t in m.pairs for j in m.candidate.branches[t].joints]
                if not self._allowed(body, [names[j] for j in branch_joints if j != m.root]):
                    self._known[key] = None
                    continue
                try:
                    pairs = bindable_pairs(state.selection_chains(m, self.strategy), stage.character.skeleton)
                except UserError:
                    self._known[key] = None
                    continue
                target = [stage.character.skeleton.index(n) for _, t in pairs for n in t]
                sources = sorted({self._source_index[n] for s, _ in pairs for n in s if n in self._source_index})
                self._known[key] = Option(body, key, float(m.score), stage.part_joints(target), tips,
                                          [",".join(s) + "=" + ",".join(t) for s, t in pairs], sources)
        if not fresh:
            self.options = []
            return
        floor = min(fresh.values()) - 0.25  # what a part that dropped out of the ranking counts as
        for key in set(self._smooth) | set(fresh):
            old = self._smooth.get(key, fresh.get(key, floor))
            self._smooth[key] = old + share * (fresh.get(key, floor) - old)
        best = max(self._smooth.values())
        for key in [k for k, v in self._smooth.items() if v < best - 1.0]:
            del self._smooth[key]
        if len(self._known) > 2048:  # a creature edited under a long choice: start afresh
            self._known = {k: v for k, v in self._known.items() if k in self._smooth}
        options = []
        for key, score in self._smooth.items():
            opt = self._known.get(key)
            if opt is None or key in skipped or not opt.joints or opt.joints & held:
                continue
            opt.score = score
            options.append(opt)
        options.sort(key=lambda o: (-o.score, o.key))
        if not options and skipped:
            stage.performers[self.performer].skipped.clear()  # every option skipped: start over
        self.options = options

    def update(self, now: float):
        """One frame: rank a new frame, then the gesture and the dwell; returns None,
        ("cycle", option) or ("select", option)."""
        frame = self.tap.latest
        if frame is None or frame.positions is None:
            return None
        if self.tap.frames != self._ranked_frames:
            self._ranked_frames = self.tap.frames
            since = min(max(now - self._fresh_at, 0.0), FRESH)
            self._fresh_at = now
            self._rank(smoothing_share(since))
        if now - self._fresh_at > FRESH:
            # No new frame: the child is hidden or gone; an old frame is not a child holding still.
            self._restart()
            return None
        best = self._keep_or_best()
        # Another part highlighted goes on counting where its joints held still (the left arm
        # for the right): the child held still all along.
        self.current = best
        pos, conf = metres(self.person.bmap, frame)
        if self.gesture.update(now, pos, conf):
            self._restart()
            # Skip what the child was looking at: the part they last held still for a while
            # (the gesture itself moves them away from it), else the one shown now.
            seen = self._dwelled if self._dwelled is not None and now - self._dwelled[1] <= RECENT else None
            target = seen[0] if seen is not None else best
            self._dwelled = None
            return ("cycle", target) if target is not None else None
        if best is None or self.person.quality:
            # Nothing to pick, or the child is seen badly: the device feed holds their last
            # good pose through a dropout, and a held pose is not a child holding still.
            self._restart()
            return None
        held = self.still.update(now, pos, best.sources or None)
        if self.gesture.busy:
            # Hands joined above the head: the skip gesture may be under way; it is no part to pick.
            self.progress, self._steady = 0.0, None
            return None
        # A child who cannot keep still but keeps showing the same part (arms swinging about
        # one pose) is choosing it too, more slowly; walking is not.
        if self._steady is None or self._steady[0] != best.key:
            self._steady = (best.key, now)
        steady = min(now - self._steady[1], self.still.root_still) / self.steady if self.steady > 0 else 0.0
        self.progress = min(max(held / self.dwell, steady), 1.0)
        if self.progress >= DWELLED:
            self._dwelled = (best, now)
        if self.progress >= 1.0:
            self._restart()
            return "select", best
        return None

    def _restart(self) -> None:
        """Nothing held so far counts (the ring empties)."""
        self.still.reset()
        self.progress = 0.0
        self._steady = None

    def _keep_or_best(self) -> Option | None:
        """The option to highlight: the one shown before while it stays within HYSTERESIS of
        the best score (near-equal parts must not flicker, or no dwell could finish)."""
        if not self.options:
            return None
        best = self.options[0]
        if self.current is not None:
            same = next((o for o in self.options if o.key == self.current.key), None)
            if same is not None and same.score >= best.score - HYSTERESIS:
                return same
        return best
