"""Matching in the loop (paper §4, issue 3 "Matching in the loop"): while matching is on, every
tick ranks the latest source frame against the character and publishes the top k; the user (or a
script) cycles through them and selects one, which binds the chains and starts live transfer.

World layout: resource ``"matching"`` (a :class:`LiveMatch`, a ``MatchState`` that also knows
which source entity and character entity it pairs, and ``active``), resource
``"match_results"`` (a :class:`MatchResults`, replaced every tick the system ranks).

The ingest system (``systems.puppet.ingest``) drains each source's frames into its link's live
tracks and keeps no pose; before a source is linked its frames are dropped. So matching *taps*
the source: its ``poll`` is wrapped once (:func:`tap_source`) to remember the newest frame it
returned, and the ``match`` system, which runs once per frame after the ticks, turns that frame into world
positions with ``systems.retarget.live.source_world_pose``. The tap changes nothing that ingest sees.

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
from animesh.systems.puppet import Link, link_source
from animesh.systems.retarget.chains import DEFAULT_UP, DEFAULT_VIEW
from animesh.systems.retarget.live import source_world_pose

KERNELS = ("rank_entries",)  # what the match system adds to a frame (engine.jit names)

RESOURCE = "matching"
RESULTS = "match_results"

__all__ = ["LiveMatch", "MatchResults", "start_matching", "stop_matching", "match", "cycle", "select",
           "select_pairs", "add_matching", "tap_source", "rank_newest", "RESOURCE", "RESULTS"]


class _Tap:
    """The newest frame a tapped source returned, and how many it returned in all."""

    def __init__(self) -> None:
        self.latest = None
        self.frames = 0


def tap_source(source) -> _Tap:
    """Wrap ``source.poll`` (once) so the newest frame it returns is kept; returns the tap."""
    tap = getattr(source, "_match_tap", None)
    if isinstance(tap, _Tap):
        return tap
    tap = _Tap()
    poll = source.poll

    def tapped(now):
        frames = poll(now)
        if frames:
            tap.latest = frames[-1]
            tap.frames += len(frames)
        return frames

    try:
        source.poll = tapped
        source._match_tap = tap
    except AttributeError:
        raise UserError(f"source {getattr(source, 'name', source)!r} cannot be observed for matching "
                        f"(its poll cannot be wrapped)") from None
    return tap


class LiveMatch(MatchState):
    """A MatchState bound to a World: ``source`` (entity id of the source), ``character``
    (entity id of the character), ``active`` (rank every tick while true), ``view`` and ``up``
    also used for the bindings a selection makes; ``mirror`` rank the source as seen in a mirror
    (default, see ``systems.matching.ranking.rank``); ``tick_seconds`` the last 4096 ranking times of the
    match system (seconds)."""

    def __init__(self, world, source: int, character: int, *, view=None, top: int = 8,
                 source_joints=None, bind_view=DEFAULT_VIEW, bind_up=DEFAULT_UP,
                 mirror: bool = True, source_view=None) -> None:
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
        self._target_key = None
        super().__init__(ch.skeleton.parent, character_positions(ch), sk.parent,
                         target_names=ch.skeleton.names, source_names=sk.names,
                         source_joints=source_joints, view=view, top=top, mirror=mirror, source_view=source_view)
        self._target_key = self._key(ch)

    @staticmethod
    def _key(character) -> tuple:
        sk = character.skeleton
        return (id(sk), sk.joint_count, character.modeling.tobytes(), sk.offset.tobytes())

    def follow_target(self, character) -> None:
        """Rebuild the target's hierarchy (cached) only when its skeleton or modeling changed."""
        key = self._key(character)
        if key != self._target_key:
            self.set_target(character.skeleton.parent, character_positions(character), character.skeleton.names)
            self._target_key = key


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
    """Turn matching on for ``source`` → ``character``: taps the source and inserts the
    ``"matching"`` resource; returns it. ``mirror``: rank the source as seen in a mirror (the
    paper's "looking in a mirror"); None decides from the device's forward axis and the view
    (:func:`systems.matching.views.needs_mirror`: a Kinect already shows its performer mirrored); other
    keyword arguments: see LiveMatch; ``source_view`` "device" (the default) looks at the source
    from its device's natural view where it has one (systems.matching.ranking.source_view_for)."""
    src = world.get("source", source)
    topo = src.topology if src is not None else None
    sv, mirror = source_view_for(getattr(topo, "view", None), kw.pop("source_view", "device"), mirror,
                                 topo.forward if topo is not None else None, kw.get("view"))
    state = LiveMatch(world, source, character, mirror=mirror, source_view=sv, **kw)
    tap_source(world.get("source", source))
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
    """Rank the newest frame of ``state``'s source against its character (following an edited
    character); returns that frame's device time, or None when there is no source, character
    or frame yet. What :func:`match` does for the ``"matching"`` resource, for any LiveMatch
    (several performers, each with their own)."""
    source = world.get("source", state.source)
    character = world.get("character", state.character)
    if source is None or character is None:
        return None
    tap = tap_source(source)
    frame = tap.latest
    if frame is None:
        return None
    t0 = time.perf_counter()
    state.follow_target(character)
    wp, _ = source_world_pose(source.topology.skeleton, frame)
    state.rank_frame(wp)
    state.tick_seconds.append(time.perf_counter() - t0)
    return float(frame.t_device)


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
    schedule.add(match, "interpolate", after=("ingest",), reads=("source", "character", "clock", RESOURCE),
                 writes=(RESULTS, RESOURCE))


def tick_stats(state: LiveMatch) -> dict:
    """p50 / p99 / max of the match system's ranking time, in milliseconds."""
    a = np.asarray(state.tick_seconds, np.float64) * 1e3
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max())}
