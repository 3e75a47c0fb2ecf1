"""Character: what a user animates and edits — a skeleton, its skin, its modeling pose, its
bindings into a motion library. Scenes build them, edits change them, the World packs them."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from animesh.components import quat
from animesh.components.binding import ChainBinding, empty_bindings
from animesh.components.motion import MotionTrack, Take
from animesh.components.skeleton import Skeleton
from animesh.components.skin import Skin

LOOP = "loop"  # meta key of the loop points: {"in": seconds, "out": seconds or None}


@dataclass
class Character:
    """skeleton; skin (or None); modeling : (J, 4) float64 modeling rotations;
    bindings : BINDING_DTYPE rows (one per bound bone); chains : how each chain binding was made;
    tracks : the motion library (MotionTrack list, indexed by ``bindings['track']``);
    takes : the recorded passes (Take list; each names the tracks it recorded);
    default_binds : (source chain names, target chain names) pairs a scene suggests."""

    name: str
    skeleton: Skeleton
    skin: Skin | None = None
    modeling: np.ndarray | None = None
    bindings: np.ndarray = field(default_factory=lambda: empty_bindings(0))
    chains: list[ChainBinding] = field(default_factory=list)
    tracks: list[MotionTrack] = field(default_factory=list)
    default_binds: list[tuple[list[str], list[str]]] = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    takes: list[Take] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.modeling is None:
            self.modeling = quat.identity(self.skeleton.joint_count)
        self.modeling = np.asarray(self.modeling, dtype=np.float64).reshape(-1, 4)

    def muted_tracks(self) -> set[int]:
        """Indices of the tracks whose takes are muted (their chains drive nothing)."""
        return {k for t in self.takes if t.muted for k in t.tracks}

    def motion_end(self) -> float:
        """Where the last bound track ends in character time (a chain's ``time_offset`` taken
        into account: a track shifted later ends later); 0 without chains."""
        ends = [self.tracks[c.track].duration - c.time_offset for c in self.chains]
        return max(max(ends, default=0.0), 0.0)

    def take_start(self, take: Take) -> float:
        """Where ``take`` begins on the timeline now: a time shift moves its chains
        (``time_offset``) and not the ``start`` it was recorded at, so the chains say where it
        plays; a take whose chains are gone keeps its recorded start."""
        offsets = [-c.time_offset for c in self.chains if c.track in take.tracks]
        return float(min(offsets)) if offsets else float(take.start)

    def timeline_end(self) -> float:
        """Where the last take ends on the timeline, as each plays now (0 without takes)."""
        return max((self.take_start(t) + t.duration for t in self.takes), default=0.0)

    def loop_points(self) -> tuple[float, float]:
        """(in, out) timeline seconds the loop plays between: ``meta["loop"]`` (set by the
        ``set_loop`` edit), an out left open meaning the end of the last take."""
        lp = self.meta.get(LOOP)
        a = float(lp.get("in", 0.0)) if isinstance(lp, dict) else 0.0
        b = lp.get("out") if isinstance(lp, dict) else None
        return a, self.timeline_end() if b is None else float(b)

    def shapes(self) -> list[list[str]]:
        """Joint names of each connected shape (one per root), in joint order."""
        sk = self.skeleton
        return [[sk.names[i] for i in sk.subtree(r)] for r in sk.roots()]
