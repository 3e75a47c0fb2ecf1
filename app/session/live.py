"""A Session for a show without commands: ``demo`` (and ``demo --matching``) build theirs here."""
from __future__ import annotations

from animesh.app.session.core import Session
from animesh.components.character import Character
from animesh.engine.clock import DEFAULT_DT
from animesh.systems import puppet
from animesh.systems.editing.log import EditLog


def live_session(character: Character, source, pairs=(), rest: str = "auto", dt: float = DEFAULT_DT) -> Session:
    """A Session around ``character`` and the Source ``source`` (opened here), with ``pairs``
    ((source chain, target chain) names) bound live from the rest pose ``rest``
    (systems.puppet.link_source) and no root motion: what ``demo`` runs, a show without
    commands, ticked through :meth:`Session.frame` like every other live path."""
    s = Session(dt)
    s.open_log(EditLog(character))
    source.open()
    s.attach_source(source)
    if pairs:
        puppet.link_source(s.world, s.se, s.ce, source, [(list(a), list(b)) for a, b in pairs], rest=rest)
    return s
