"""The one function that builds a World (docs/DESIGN.md §8): the puppet schedule, with the
match system when asked, a character, a source and its live link. ``Session``, ``replay`` and
the demos all build theirs here."""
from __future__ import annotations

from animesh.engine.clock import DEFAULT_DT
from animesh.systems import match_system
from animesh.systems import puppet
from animesh.systems.layout import spawn_character
from animesh.systems.retarget.chains import DEFAULT_UP, DEFAULT_VIEW


def build_world(character=None, source=None, pairs=(), *, dt: float = DEFAULT_DT, with_skin: bool = True,
                matching: bool = False, view=None, up=None, rest: str = "auto"):
    """A World and its Loop: ``(world, loop, character entity or None, source entity or None)``.

    character : a components Character to spawn (or None: a session loads one later);
    source : a Source to spawn and open (or None); pairs : (source chain, target chain) names
    to link live (systems.puppet.link_source, with ``view``/``up``/``rest``); ``matching``:
    the schedule also runs the match system (systems.match_system)."""
    sched = puppet.puppet_schedule(with_skin=with_skin)
    if matching:
        match_system.add_matching(sched)
    world, loop = puppet.make_world(dt=dt, schedule=sched)
    ce = spawn_character(world, character) if character is not None else None
    se = world.spawn(objects={"source": source}) if source is not None else None
    world.apply_commands()
    if source is not None:
        source.open()
        if pairs:
            puppet.link_source(world, se, ce, source, pairs, view=DEFAULT_VIEW if view is None else view,
                               up=DEFAULT_UP if up is None else up, rest=rest)
    return world, loop, ce, se
