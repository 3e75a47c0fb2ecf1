"""Matching in the loop (paper §4): while matching is on, every
tick ranks the latest source frame against the character and publishes the top k; the user (or a
script) cycles through them and selects one, which binds the chains and starts live transfer.

World layout: resource ``"matching"`` (a :class:`LiveMatch`, a ``MatchState`` that also knows
which source entity and character entity it pairs, and ``active``), resource
``"match_results"`` (a :class:`MatchResults`, replaced every tick the system ranks).

The ingest system (``systems.puppet.ingest``) keeps each source's newest frame and its world
pose in the World (the ``capture`` resource, systems.capture); the ``match`` system, which runs
once per frame after the ticks, declares that it reads it and ranks only when a new frame
arrived there (or the character changed). Nothing wraps the source.

Screen space: the source's positions are taken in its own axes and the target's in the world's,
both seen with the state's view (default front, as ``animesh match``): a source whose topology
is not +Y up should be matched with a view that suits both. The source is seen in a mirror by
default (``mirror=True``, see ``systems.matching``): that assumes its performer faces the view's
camera in the source's axes (a BVH or clip: facing +Z, seen by the front view); a source whose
positions already show the performer as a mirror would is matched with ``mirror=False``.
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from animesh.engine.errors import UserError
from animesh.systems.matching.ranking import (
    Match,
    MatchState,
    bindable_pairs,
    character_positions,
    source_view_for,
)
from animesh.systems.capture import CAPTURE
from animesh.systems.puppet import Link, link_source
from animesh.systems.retarget.chains import DEFAULT_UP, DEFAULT_VIEW

KERNELS = ("rank_entries",)  # what the match system adds to a frame (engine.jit names)

RESOURCE = "matching"
RESULTS = "match_results"

__all__ = ["LiveMatch", "MatchResults", "start_matching", "stop_matching", "match", "cycle", "select",
           "select_pairs", "add_matching", "rank_newest", "RESOURCE", "RESULTS"]


class LiveMatch(MatchState):
    """A MatchState bound to a World: ``source`` (entity id of the source), ``character``
    (entity id of the character), ``active`` (rank every tick while true), ``view`` and ``up``
    also used for the bindings a selection makes; ``mirror`` rank the source as seen in a mirror
    (default, see ``systems.matching.ranking.rank``); ``tick_seconds`` the last 4096 ranking times of the
    match system (seconds)."""

    def __init__(self, world, source: int, character: int, *, view=None, top: int = 8,
                 source_joints=None, bind_view=DEFAULT_VIEW, bind_up=DEFAULT_UP,
                 mirror: bool = True, source_view=None, runner_ups: bool = True) -> None:
        world.apply_commands()
        src = world.get("source", source)
        ch = world.get("character", character)
        if src is None:
            raise UserError(f"matching: entity {source} has no source")
        if ch is None:
            raise UserError(f"matching: entity {character} has no character")
        sk = src.topology.skeleton
        self.source = int(source)
        self.character = int(character)
        self.active = True
        self.bind_view, self.bind_up = bind_view, bind_up
        self.tick_seconds: deque = deque(maxlen=4096)
        self.ranked_frames = -1   # the source's capture count at the last ranking
        self._target_key = None
        super().__init__(ch.skeleton.parent, character_positions(ch), sk.parent,
                         target_names=ch.skeleton.names, source_names=sk.names,
                         source_joints=source_joints, view=view, top=top, mirror=mirror, source_view=source_view,
                         runner_ups=runner_ups)
        self._target_key = self._key(ch)

    @staticmethod
    def _key(character) -> tuple:
        """What the ranked hierarchy depends on, by value (no object identity)."""
        sk = character.skeleton
        return (tuple(sk.names), sk.parent.tobytes(), character.modeling.tobytes(), sk.offset.tobytes())

    def follow_target(self, character) -> bool:
        """Rebuild the target's hierarchy only when its skeleton or modeling changed; True then."""
        key = self._key(character)
        if key == self._target_key:
            return False
        self.set_target(character.skeleton.parent, character_positions(character), character.skeleton.names)
        self._target_key = key
        return True


@dataclass
class MatchResults:
    """What the match system published: ``matches`` the top k of the latest ranked frame
    (Match objects), ``cursor`` the entry under the cursor, ``count`` entries scored in all,
    ``notes``, ``time`` the engine time the frame's fixed steps reach (``clock.frame_end``: the
    time ingest polled up to), ``t_device`` the ranked frame's device time, ``seconds`` how long
    the ranking took, ``chains`` the pairs the last selection bound."""

    matches: list[Match]
    cursor: int
    count: int
    notes: list[str]
    time: float
    t_device: float
    seconds: float
    chains: list = field(default_factory=list)

    @property
    def current(self) -> Match | None:
        return self.matches[self.cursor] if self.matches else None


def start_matching(world, source: int, character: int, *, mirror: bool | None = None, **kw) -> LiveMatch:
    """Turn matching on for ``source`` → ``character``: inserts the ``"matching"`` resource;
    returns it. ``mirror``: rank the source as seen in a mirror (the
    paper's "looking in a mirror"); None decides from the device's forward axis and the view
    (:func:`systems.matching.views.needs_mirror`: a Kinect already shows its performer mirrored); other
    keyword arguments: see LiveMatch; ``source_view`` "device" (the default) looks at the source
    from its device's natural view where it has one (systems.matching.ranking.source_view_for)."""
    src = world.get("source", source)
    topo = src.topology if src is not None else None
    sv, mirror = source_view_for(getattr(topo, "view", None), kw.pop("source_view", "device"), mirror,
                                 topo.forward if topo is not None else None, kw.get("view"))
    state = LiveMatch(world, source, character, mirror=mirror, source_view=sv, **kw)
    world.insert_resource(RESOURCE, state)
    return state


def stop_matching(world) -> None:
    state = world.resource(RESOURCE)
    if state is not None:
        state.active = False


def _state(world) -> LiveMatch:
    state = world.resource(RESOURCE)
    if state is None:
        raise UserError("matching is not on: start it first")
    return state


def _publish(world, state: LiveMatch, t_device: float, seconds: float) -> MatchResults:
    r = state.ranking
    clock = world.resource("clock")
    res = MatchResults(list(state.matches), state.cursor, r.count if r else 0, list(r.notes) if r else [],
                       float(clock.frame_end) if clock is not None else float("nan"), t_device, seconds)
    world.insert_resource(RESULTS, res)
    return res


def match(world) -> None:
    """System (stage ``interpolate``, once per frame after the ticks): rank the newest frame of the matched source
    while ``world.resource("matching").active``; publish ``"match_results"``."""
    state = world.resource(RESOURCE)
    if state is None or not state.active:
        return
    ranked = rank_newest(world, state)
    if ranked is not None:
        _publish(world, state, ranked, state.tick_seconds[-1])


def rank_newest(world, state: LiveMatch):
    """Rank the newest captured frame of ``state``'s source against its character (following
    an edited character) when a frame arrived since the last ranking or the character changed;
    returns that frame's device time, or None when there is no source, character or frame yet,
    or nothing new. What :func:`match` does for the ``"matching"`` resource, for any LiveMatch
    (several performers, each with their own)."""
    character = world.get("character", state.character)
    cap = (world.resource(CAPTURE) or {}).get(state.source)
    if character is None or cap is None or cap.latest is None:
        return None
    t0 = time.perf_counter()
    changed = state.follow_target(character)
    if cap.total == state.ranked_frames and not changed:
        return None
    state.ranked_frames = cap.total
    state.rank_frame(cap.world_pos)
    state.tick_seconds.append(time.perf_counter() - t0)
    return float(cap.latest.t_device)


def cycle(world, step: int = 1) -> Match | None:
    """Move the cursor ``step`` entries (+1 next, -1 previous, wrapping); returns the entry."""
    state = _state(world)
    for _ in range(abs(int(step))):
        state.next() if step > 0 else state.prev()
    res = world.resource(RESULTS)
    if res is not None:
        res.cursor = state.cursor
    return state.current


def _check_bindable(skeleton, names, what: str) -> None:
    try:
        skeleton.chain(list(names))
    except (KeyError, ValueError) as e:
        raise UserError(f"{what} chain {','.join(names)}: {e}; choose another candidate") from None


def select_pairs(world, pairs, *, stop: bool = True) -> Link:
    """Bind ``pairs`` of (source joint names, target joint names), root→tip, as the live link of
    the matched source (replacing its previous link): the manual override of Figure 2, and what
    :func:`select` calls. ``stop``: turn matching off (the performer now drives the part)."""
    state = _state(world)
    source = world.get("source", state.source)
    character = world.get("character", state.character)
    pairs = [(list(s), list(t)) for s, t in pairs]
    if not pairs:
        raise UserError("select: no chain pairs to bind")
    for s, t in pairs:
        _check_bindable(source.topology.skeleton, s, "source")
        _check_bindable(character.skeleton, t, "target")
    link = link_source(world, state.source, state.character, source, pairs, view=state.bind_view, up=state.bind_up)
    res = world.resource(RESULTS)
    if res is not None:
        res.chains = pairs
    if stop:
        state.active = False
    return link


def select(world, strategy: str = "stop", *, stop: bool = True) -> Link:
    """Bind the entry under the cursor (Figure 5: ``"stop"`` at the sub-tree's branch tips, the
    rest carried rigidly, or ``"extend"`` to a leaf) and start live transfer. The chains are
    bound as ``systems.matching.bindable_pairs`` makes them (without the shared root's bone)."""
    state = _state(world)
    if state.current is None:
        raise UserError("select: no candidate to select (no frame ranked yet, or nothing matched)")
    character = world.get("character", state.character)
    pairs = bindable_pairs(state.selection_chains(state.current, strategy), character.skeleton)
    return select_pairs(world, pairs, stop=stop)


def add_matching(schedule) -> None:
    """Register :func:`match` in ``schedule`` (stage ``interpolate``: once per frame, after the
    frame's ticks ingested the source)."""
    schedule.add(match, "interpolate", after=("ingest",), reads=(CAPTURE, "character", "clock", RESOURCE),
                 writes=(RESULTS, RESOURCE))


def tick_stats(state: LiveMatch) -> dict:
    """p50 / p99 / max of the match system's ranking time, in milliseconds."""
    a = np.asarray(state.tick_seconds, np.float64) * 1e3
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max())}
