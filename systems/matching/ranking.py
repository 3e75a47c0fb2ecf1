"""Match ranking (paper §4.2, DESIGN §4 "Match ranking") and the matching state of the live loop.

Both trees are projected to screen space with one camera (orthographic); the source's screen x
is then negated (``mirror``, on by default, see below); each is translated so its root is at the
origin and scaled so its longest projected branch has length 1; a source with m branches is
scored against every m-subset of every candidate's n ≥ m branches, each subset by its best of the
m! assignments. All entries of all levels are ranked together: score descending
(scores within 1e-9 are ties), then the smaller length error, then level, then root joint index,
then subset in lexicographic order of branch tip indices.

The score is the sum over the m pairs of the cosine similarity of the paired screen-space branch
directions (unit vectors), the paper's own words ("the sum of cosine similarities"; DESIGN §4).
A sum of raw dot products of the paired branch vectors after scaling the longest branch to 1
would reward long target branches: a target whose branches are all as long as the
source's longest one outscores the source's own shape whenever the source's branches differ in
length (a Mixamo hand matches its mirror hand better than itself; the mocapbank skeleton seen
from the front prefers its legs to its own arms-and-head). With cosines the score is at most m,
and exactly m when every pair is parallel, so a target that contains the source's own shape (at
any scale, anywhere) always has the best possible score. Branch lengths still count, second:
among scores within 1e-9, the entry with the smaller sum of squared differences of the
normalised branch vectors (``Match.length_error``) ranks first, so the identical shape beats a
merely parallel one.

The mirror (paper §4.2: "similar to looking in a mirror"). A performer facing the capture device
watches the screen as a mirror: raising the left hand, they expect the part on the screen's left
to answer. The camera sees that hand on screen right, so the source's projection is mirrored
(screen x negated) before normalisation, and the performer's left side is compared with the
target's screen left. This assumes the source's performer faces the view's camera: a BVH or a
recording (performer facing +Z, the front view looking along −Z), a live device whose
positions are given with the performer facing the front camera. With ``mirror=False`` the
source is compared as the camera sees it (a source that already is a mirror image, or a
comparison of two skeletons as they stand). The squid's default bindings follow the mirror
(``scenes.squid``: the performer's LeftArm drives tentacle0 on screen left, −X).

Only entries that bind are ranked (given the target's parent array, as every caller in the
engine gives it): each target branch of an entry must be a chain of bones, run either
parent→child or child→parent. A branch that runs child→parent (from a hip up to the
skeleton's root) is bound reversed: source and target chain both read tip→root, so the target
chain runs parent→child as a binding must, and each source bone still drives the target bone
it was paired with. A branch that runs up and then down again (through a joint both ends
hang from) drives no joint the way it reads, and a branch of zero length has no direction:
such entries are left out and a note counts them. Source chains bind whichever way they run
(a path against parent→child is read from the joints' positions, see
``systems.retarget.chains.path_indices``).

Degenerate cases give notes, not exceptions:
- a source with more branches than any candidate: its longest (projected) branches are kept, as
  many as the richest candidate has, and a note says which were dropped;
- a branch seen end-on (projected length ≤ 5 % of its length): its direction is noise, so it
  contributes 0 to every score it takes part in, and a note says so; a source seen entirely
  end-on is not ranked (a note asks for another view); a sub-tree seen entirely end-on scores 0
  for every subset;
- a single-chain target: see ``systems.matching.abstraction`` (root in the middle, two ends as branches).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache
from itertools import combinations, permutations
from math import comb

import numpy as np

from animesh.engine.errors import UserError, listing
from animesh.systems.fk import forward_kinematics
from animesh.systems.kernels.matching import ENDON_RATIO, TIE, rank_entries
from animesh.systems.matching.abstraction import (
    Branch,
    Candidate,
    Hierarchy,
    SourceShape,
    hierarchy_for,
    simplify_source,
)
from animesh.systems.matching.reference import rank_entries as ref
from animesh.systems.matching.runner_up import runner_up_pairing
from animesh.systems.matching.views import (
    VIEWS,
    View,
    as_view,
    mirror_screen,
    needs_mirror,
    suggest_view,
)

MAX_ENTRIES = 20_000_000


# --------------------------------------------------------------------------------------------
# ranking


@dataclass(frozen=True)
class Match:
    """One ranked entry: a candidate sub-tree with one subset of its branches.

    score : sum of the pairs' cosine similarities (at most m); length_error : sum of squared
    differences of the paired normalised branch vectors (0 for the identical shape);
    pairs : (source branch index, candidate branch index) in source branch order; runner_up :
    "" for a ranked entry, "other side" or "next best" for an entry offered again with its
    branches paired another way (only when fewer entries rank than were asked for)."""

    rank: int
    score: float
    level: int
    root: int
    candidate: Candidate
    subset: tuple[int, ...]
    pairs: tuple[tuple[int, int], ...]
    endon: tuple[bool, ...] = ()
    length_error: float = 0.0
    runner_up: str = ""

    def key(self) -> tuple:
        return (self.level, self.root, self.subset) + ((self.runner_up,) if self.runner_up else ())


@dataclass
class Ranking:
    """``matches`` the top entries; ``count`` entries scored in all; ``scores`` (count,) of all
    entries in ranked order; ``source`` the simplified source as used (after any fallback)."""

    matches: list[Match]
    count: int
    notes: list[str]
    seconds: float
    source: SourceShape | None
    view: View
    scores: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mirror: bool = True


@lru_cache(maxsize=64)
def _perm_table(m: int) -> np.ndarray:
    return np.array(list(permutations(range(m))), np.int64).reshape(-1, m)


def _tables(h: Hierarchy, m: int):
    """Subset tables and entry offsets of hierarchy ``h`` for m source branches (cached on h)."""
    hit = h.cache.get(("tables", m))
    if hit is not None:
        return hit
    counts = np.diff(h.branch_offsets)
    per = np.array([comb_count(int(n), m) for n in counts], np.int64)
    total = int(per.sum())
    if total > MAX_ENTRIES:
        raise UserError(f"{total} candidate matches for a {m}-branch source exceed {MAX_ENTRIES}: "
                        f"choose fewer source joints")
    entry_off = np.concatenate([[0], np.cumsum(per)]).astype(np.int64)
    max_n = int(counts.max()) if len(counts) else 0
    comb_off = np.zeros(max_n + 2, np.int64)
    rows = []
    start = 0
    for n in sorted(set(int(x) for x in counts if x >= m)):
        comb_off[n] = start
        t = np.array(list(combinations(range(n), m)), np.int64).reshape(-1, m)
        rows.append(t)
        start += len(t)
    table = np.concatenate(rows) if rows else np.zeros((0, max(m, 1)), np.int64)
    entry_cand = np.repeat(np.arange(len(counts)), per)
    out = (table, comb_off, _perm_table(m), entry_off, entry_cand)
    h.cache[("tables", m)] = out
    return out


def comb_count(n: int, m: int) -> int:
    return comb(n, m) if n >= m else 0


def source_units(v: np.ndarray, l2: np.ndarray, l3: np.ndarray) -> np.ndarray:
    """(m, 2) unit directions of screen vectors ``v`` with projected lengths ``l2`` and 3D
    lengths ``l3``; zero rows for branches seen end-on (they must not vote)."""
    ok = (l2 > ENDON_RATIO * l3) & (l2 > 0)
    out = np.zeros_like(v)
    out[ok] = v[ok] / np.linalg.norm(v[ok], axis=1, keepdims=True)
    return out


def source_vectors(source: SourceShape, proj: np.ndarray, mirror: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(m, 2) normalised screen vectors of a source, with (m,) projected and 3D lengths.

    proj (2, 3) screen rows; mirror: negate the screen x (see the module docstring), before the
    scaling so that the longest branch still has length 1."""
    root = np.asarray(source.root_position)
    d3 = np.array([b.end for b in source.branches], np.float64).reshape(-1, 3) - root
    v = d3 @ proj.T
    if mirror:
        v = mirror_screen(v)
    l2 = np.linalg.norm(v, axis=1)
    l3 = np.linalg.norm(d3, axis=1)
    longest = l2.max() if len(l2) else 0.0
    return (v / longest if longest > 1e-12 * max(l3.max(initial=0.0), 1e-300) else np.zeros_like(v)), l2, l3


def path_direction(parent, joints) -> int:
    """1 when ``joints`` (indices) run parent→child, -1 when they run child→parent, 0 when
    neither (a path that turns at a joint both ends hang from, or a single joint)."""
    if len(joints) < 2:
        return 0
    down = all(int(parent[b]) == a for a, b in zip(joints[:-1], joints[1:]))
    if down:
        return 1
    up = all(int(parent[a]) == b for a, b in zip(joints[:-1], joints[1:]))
    return -1 if up else 0


def bound_target_joints(parent, joints) -> tuple[list[int], bool]:
    """(target joints as bound, reversed?) of a target branch ``joints`` (indices): reversed when
    it runs child→parent, then without its first joint when other bones also leave that joint
    and three joints or more remain (see :func:`bindable_pairs`)."""
    parent = np.asarray(parent)
    t = [int(j) for j in joints]
    rev = path_direction(parent, t) == -1
    if rev:
        t = t[::-1]
    if len(t) >= 3 and int(np.count_nonzero(parent == t[0])) > 1:
        t = t[1:]
    return t, rev


def bindable_branches(hierarchy: Hierarchy, parent, positions) -> np.ndarray:
    """(B,) bool per branch of ``hierarchy``: the branch can be bound (a chain of bones one way
    or the other whose bound part, :func:`bound_target_joints`, has a length). ``positions``
    (N, 3) the target's joint positions. Cached on the hierarchy per parent array."""
    parent = np.asarray(parent, np.int64)
    positions = np.asarray(positions, np.float64)
    key = ("bindable", parent.tobytes())
    hit = hierarchy.cache.get(key)
    if hit is not None:
        return hit
    out = np.zeros(len(hierarchy.tip_pos), bool)
    i = 0
    for c in hierarchy.candidates:
        for b in c.branches:
            if path_direction(parent, b.joints) != 0:
                t, _ = bound_target_joints(parent, b.joints)
                p = positions[t]
                out[i] = len(t) >= 2 and float(np.linalg.norm(p[-1] - p[0])) > 1e-9
            i += 1
    hierarchy.cache[key] = out
    return out


def _entry_mask(hierarchy: Hierarchy, ok, table, comb_off, entry_off, count: int) -> np.ndarray:
    """(count,) bool: the entries all of whose branches are ``ok`` ((B,) bool)."""
    ok = np.asarray(ok, bool)
    if ok.all():
        return np.ones(count, bool)
    counts = np.diff(hierarchy.branch_offsets)
    per = np.diff(entry_off)
    cand = np.repeat(np.arange(len(counts)), per)
    local = np.arange(count) - entry_off[cand]
    rows = table[comb_off[counts[cand]] + local]
    return ok[hierarchy.branch_offsets[cand][:, None] + rows].all(axis=1)


def rank(hierarchy: Hierarchy, source: SourceShape, view=None, top: int | None = 10,
         names_source=None, names_target=None, use_reference: bool = False,
         every_level: bool = False, mirror: bool = True, source_view=None, bindable=None,
         runner_ups: bool = True) -> Ranking:
    """Rank every (candidate, m-subset) entry of every level of ``hierarchy`` for ``source``.

    view : anything :func:`as_view` accepts; top : how many matches to materialise (None: all);
    mirror : compare the source as seen in a mirror (its screen x negated; default, see the
    module docstring), False: as the camera sees it;
    names_* : joint names, only for readable notes; use_reference : score with the numpy twin;
    every_level : after the top entries, also the best entry of each level that has none among
    them (each keeps its global ``rank``), so that every level of detail shows;
    source_view : the view the source is projected with (None: ``view``), e.g. the device's
    natural view (a Leap hand from above) while the target is seen from the front;
    bindable (B,) bool per hierarchy branch (:func:`bindable_branches`): given, only the entries
    whose branches all bind are ranked (see the module docstring); runner_ups : when fewer
    entries rank than ``top``, offer each again with its branches paired another way
    (:func:`_runner_ups`; False: a caller that only wants the ranked sub-trees, every frame)."""
    t0 = time.perf_counter()
    v = as_view(view)
    proj = v.matrix()
    sproj = proj if source_view is None else as_view(source_view).matrix()
    notes = list(hierarchy.notes) + list(source.notes)
    src, l2, l3 = source_vectors(source, sproj, mirror)
    sname = (lambda i: repr(names_source[i])) if names_source is not None else (lambda i: f"joint {i}")
    tname = (lambda i: repr(names_target[i])) if names_target is not None else (lambda i: f"joint {i}")
    for i, b in enumerate(source.branches):
        if l2[i] <= ENDON_RATIO * l3[i]:
            notes.append(f"source branch ending at {sname(b.tip)} is seen end-on: it contributes 0 to every score")
    max_n = hierarchy.max_branches
    if source.m == 0 or max_n == 0:
        notes.append("nothing to match: " + ("the source has no branch" if source.m == 0 else "the target has no candidate"))
        return Ranking([], 0, notes, time.perf_counter() - t0, source, v, mirror=mirror)
    if not np.any(src) or not np.any(l2 > ENDON_RATIO * l3):
        notes.append("the source is seen entirely end-on: choose another view")
        return Ranking([], 0, notes, time.perf_counter() - t0, source, v, mirror=mirror)
    if source.m > max_n:
        order = sorted(range(source.m), key=lambda i: (-l2[i], i))
        keep = sorted(order[:max_n])
        dropped = [sname(source.branches[i].tip) for i in order[max_n:]]
        notes.append(f"source has {source.m} branches but no candidate has more than {max_n}: "
                     f"matching its {max_n} longest, without the branches ending at {listing(dropped)}")
        source = SourceShape(source.root, source.root_position, tuple(source.branches[i] for i in keep),
                             source.joints, source.notes)
        src, l2, l3 = source_vectors(source, sproj, mirror)
    m = source.m
    table, comb_off, perms, entry_off, entry_cand = _tables(hierarchy, m)
    unit = source_units(src, l2, l3)
    if use_reference:
        scores, ssd, best_perm, endon, degenerate = ref(hierarchy.root_pos, hierarchy.tip_pos,
                                                        hierarchy.branch_offsets, proj, src, unit)
    else:
        scores, ssd, best_perm, endon, degenerate = rank_entries(
            hierarchy.root_pos, hierarchy.tip_pos, hierarchy.branch_offsets, proj, src, unit,
            table, comb_off, perms, entry_off)
    # Entries are generated in (level, root, subset) order, so the entry index breaks the ties
    # that the score and the length error (both to 1e-9) leave.
    quant = np.rint(scores / TIE).astype(np.int64)
    qssd = np.rint(ssd / TIE).astype(np.int64)
    order = np.lexsort((np.arange(len(scores)), qssd, -quant))
    if bindable is not None and len(order):
        mask = _entry_mask(hierarchy, bindable, table, comb_off, entry_off, len(scores))
        if not mask.all():
            notes.append(f"{int((~mask).sum())} of {len(scores)} candidate matches are left out: a target "
                         f"chain of each turns at a joint both its ends hang from, or has no length, "
                         f"and cannot be bound")
            order = order[mask[order]]
    # A sub-tree whose branches have no length at all (joints on top of each other) is not
    # seen end-on from this view but from every view: say which it is.
    flat = np.zeros(len(degenerate), bool)
    for c in np.flatnonzero(degenerate):
        a, b = hierarchy.branch_offsets[c], hierarchy.branch_offsets[c + 1]
        flat[c] = not np.linalg.norm(hierarchy.tip_pos[a:b] - hierarchy.root_pos[c], axis=1).max(initial=0.0) > 0
    ndeg, nflat = int((degenerate & ~flat).sum()), int(flat.sum())
    if ndeg:
        notes.append(f"{ndeg} candidate sub-tree{' is' if ndeg == 1 else 's are'} seen entirely end-on and "
                     f"score{'s' if ndeg == 1 else ''} 0")
    if nflat:
        notes.append(f"{nflat} candidate sub-tree{' has' if nflat == 1 else 's have'} joints that all sit at one "
                     f"point (bones of no length): {'it scores' if nflat == 1 else 'they score'} 0 from any view")
    k = len(order) if top is None else min(int(top), len(order))
    picks = list(range(k))
    if every_level and k < len(order):
        lv = hierarchy.level[entry_cand[order]]
        shown = set(lv[:k].tolist())
        _, first = np.unique(lv, return_index=True)
        picks += sorted(int(i) for i in first if int(lv[i]) not in shown)
    matches = []
    for r in picks:
        e = int(order[r])
        c = int(entry_cand[e])
        cand = hierarchy.candidates[c]
        sub = tuple(int(x) for x in table[comb_off[cand.n] + e - entry_off[c]])
        perm = perms[best_perm[e]]
        pairs = tuple((i, sub[int(perm[i])]) for i in range(m))
        b0 = int(hierarchy.branch_offsets[c])
        eo = tuple(bool(endon[b0 + t]) for _, t in pairs)
        matches.append(Match(r, float(scores[e]), cand.level, cand.root, cand, sub, pairs, eo, float(ssd[e])))
        for (_, t), flag in zip(pairs, eo):
            if flag:
                length = float(np.linalg.norm(np.subtract(cand.branches[t].end, cand.root_position)))
                notes.append(f"match {r}: target branch ending at {tname(cand.branches[t].tip)} "
                             + ("is seen end-on" if length > 0 else "has no length"))
    if runner_ups and top is not None and len(matches) < int(top) and m >= 2 and matches:
        matches += _runner_ups(hierarchy, matches, proj, src, unit, perms, best_perm, order, entry_cand,
                               entry_off, comb_off, table, int(top) - len(matches), notes)
    return Ranking(matches, len(order), notes, time.perf_counter() - t0, source, v, scores[order], mirror)


def _runner_ups(hierarchy, matches, proj, src, unit, perms, best_perm, order, entry_cand, entry_off,
                comb_off, table, want: int, notes) -> list[Match]:
    """Up to ``want`` more matches when fewer entries bind than were asked for: each ranked
    entry again, in rank order, with its branches paired the next-best way
    (:func:`systems.matching.runner_up.runner_up_pairing`: the performer's other side, else the
    next-best pairing); ranks continue after the entries."""
    out: list[Match] = []
    for r in range(min(want, len(order))):
        e = int(order[r])
        c = int(entry_cand[e])
        cand = hierarchy.candidates[c]
        sub = tuple(int(x) for x in table[comb_off[cand.n] + e - entry_off[c]])
        hit = runner_up_pairing(hierarchy.root_pos, hierarchy.tip_pos, hierarchy.branch_offsets, c, sub,
                                proj, src, unit, perms, int(best_perm[e]))
        if hit is None:
            break
        p, score, err, other_side = hit
        pairs = tuple((i, sub[int(perms[p][i])]) for i in range(len(src)))
        first = matches[r]
        endon = dict(zip((t for _, t in first.pairs), first.endon))
        out.append(Match(len(order) + r, score, cand.level, cand.root, cand, sub, pairs,
                         tuple(endon[t] for _, t in pairs), err,
                         runner_up="other side" if other_side else "next best"))
    if out:
        a, b = out[0].rank, out[-1].rank
        n = len(order)
        notes.append(f"only {n} {'entry ranks' if n == 1 else 'entries rank'}: match{'es' if b > a else ''} "
                     f"{a}{f'…{b}' if b > a else ''} pair{'' if b > a else 's'} the same branches "
                     f"another way: the performer's other side, or else the next-best pairing")
    return out


# --------------------------------------------------------------------------------------------
# from a match to chains


def _adjacency(parent: np.ndarray) -> list[list[int]]:
    adj: list[list[int]] = [[] for _ in range(len(parent))]
    for c, p in enumerate(parent.tolist()):
        if p >= 0:
            adj[c].append(p)
            adj[p].append(c)
    return adj


def extend_to_leaf(parent, positions, chain: list[int]) -> list[int]:
    """``chain`` (joint indices, root→tip) continued from its tip, away from the previous joint,
    along the longest path (by bone length) to a leaf; iterative."""
    parent = np.asarray(parent, np.int64)
    positions = np.asarray(positions, np.float64)
    adj = _adjacency(parent)
    if len(chain) < 2:
        return list(chain)
    tip, came = chain[-1], chain[-2]
    # Iterative DFS over the part beyond the tip: distance and predecessor per joint.
    best_len, best_node = 0.0, tip
    dist = {tip: 0.0}
    pred = {tip: came}
    stack = [tip]
    while stack:
        u = stack.pop()
        nxt = [w for w in adj[u] if w != pred[u]]
        if not nxt and (dist[u] > best_len or (dist[u] == best_len and u < best_node)):
            best_len, best_node = dist[u], u
        for w in nxt:
            dist[w] = dist[u] + float(np.linalg.norm(positions[w] - positions[u]))
            pred[w] = u
            stack.append(w)
    tail = []
    u = best_node
    while u != tip:
        tail.append(u)
        u = pred[u]
    return list(chain) + tail[::-1]


def chains_for(match: Match, source: SourceShape, target_parent, target_positions, strategy: str = "stop"):
    """Chain index pairs of a match: list of (source joints root→tip, target joints root→tip).

    strategy "stop": the target chain ends at the branch's tip node and the rest of that sub-tree
    follows rigidly (Figure 5, middle); "extend": it goes on along the longest chain of the
    sub-tree to a leaf (Figure 5, right)."""
    if strategy not in ("stop", "extend"):
        raise UserError(f"strategy {strategy!r}: use stop or extend")
    out = []
    for i, t in match.pairs:
        s = list(source.branches[i].joints)
        g = list(match.candidate.branches[t].joints)
        if strategy == "extend":
            g = extend_to_leaf(target_parent, target_positions, g)
        out.append((s, g))
    return out


# --------------------------------------------------------------------------------------------
# the live loop


class MatchState:
    """Matching while it is on: the cached target hierarchy, the current top k, a cursor.

    target_parent (N,), target_positions (N, 3); source_parent (J,); names for readable output;
    source_joints restricts the source (names or indices); source_root roots a source that
    simplifies to a chain (see :func:`simplify_source`); view as :func:`as_view` accepts;
    mirror : rank the source as seen in a mirror (default; see :func:`rank`); source_view : the
    view the source is seen from (None: ``view``; see :func:`source_view_for`); runner_ups as
    :func:`rank` has it."""

    def __init__(self, target_parent, target_positions, source_parent, *, target_names=None,
                 source_names=None, source_joints=None, view=None, top: int = 8,
                 mirror: bool = True, source_view=None, source_root=None, runner_ups: bool = True) -> None:
        self.mirror = bool(mirror)
        self.runner_ups = bool(runner_ups)
        self.source_view = None if source_view is None else as_view(source_view)
        self.source_root = source_root
        self.source_parent = np.asarray(source_parent, np.int64)
        self.source_names = list(source_names) if source_names is not None else None
        self.source_joints = source_joints
        self.view = as_view(view)
        self.top = int(top)
        self.cursor = 0
        self.ranking: Ranking | None = None
        self.set_target(target_parent, target_positions, target_names)

    def set_target(self, parent, positions, names=None) -> None:
        """Point at a (possibly edited) target; the hierarchy is rebuilt only if it changed."""
        self.target_parent = np.asarray(parent, np.int64)
        self.target_positions = np.asarray(positions, np.float64)
        self.target_names = list(names) if names is not None else None
        self.hierarchy = hierarchy_for(self.target_positions, self.target_parent)

    @property
    def matches(self) -> list[Match]:
        return self.ranking.matches if self.ranking is not None else []

    @property
    def current(self) -> Match | None:
        ms = self.matches
        return ms[self.cursor] if ms else None

    def rank_frame(self, source_positions, view=None) -> Ranking:
        """Rank one source frame (J, 3; NaN rows = joints not tracked); keeps the cursor on the
        same entry when it is still among the top k, else clamps it. A frame that cannot be
        matched gives an empty ranking whose notes say why."""
        if view is not None:
            self.view = as_view(view)
        keep = self.current.key() if self.current is not None else None
        try:
            source = simplify_source(source_positions, self.source_parent, self.source_names, self.source_joints,
                                     self.source_root)
        except UserError as e:
            # A frame with too few tracked joints must not stop the loop: publish why instead.
            self.ranking = Ranking([], 0, [str(e)], 0.0, None, self.view, mirror=self.mirror)
            self.cursor = 0
            return self.ranking
        self.ranking = rank(self.hierarchy, source, self.view, self.top, self.source_names, self.target_names,
                            mirror=self.mirror, source_view=self.source_view,
                            bindable=bindable_branches(self.hierarchy, self.target_parent, self.target_positions),
                            runner_ups=self.runner_ups)
        keys = [mt.key() for mt in self.ranking.matches]
        if keep in keys:
            self.cursor = keys.index(keep)
        else:
            self.cursor = min(self.cursor, max(len(keys) - 1, 0))
        return self.ranking

    def next(self) -> Match | None:
        if self.matches:
            self.cursor = (self.cursor + 1) % len(self.matches)
        return self.current

    def prev(self) -> Match | None:
        if self.matches:
            self.cursor = (self.cursor - 1) % len(self.matches)
        return self.current

    def selection_chains(self, candidate: Match | None = None, strategy: str = "stop") -> list[tuple[list[str], list[str]]]:
        """Chain pairs (source joint names, target joint names), root→tip, to bind for a match
        (default: the one under the cursor)."""
        match = candidate if candidate is not None else self.current
        if match is None or self.ranking is None or self.ranking.source is None:
            raise UserError("no match selected: rank a frame first")
        pairs = chains_for(match, self.ranking.source, self.target_parent, self.target_positions, strategy)
        sn = self.source_names or [str(i) for i in range(len(self.source_parent))]
        tn = self.target_names or [str(i) for i in range(len(self.target_parent))]
        return [([sn[i] for i in s], [tn[i] for i in g]) for s, g in pairs]


def match_to_json(match: Match, source: SourceShape, source_names, target_names) -> dict:
    """The CLI's JSON form of a match."""
    return {
        "rank": match.rank,
        "score": round(match.score, 9),
        "level": match.level,
        "root": target_names[match.root],
        **({"runner_up": match.runner_up} if match.runner_up else {}),
        "pairs": [{"source": [source_names[j] for j in source.branches[i].joints],
                   "target": [target_names[j] for j in match.candidate.branches[t].joints]}
                  for i, t in match.pairs],
    }


__all__ = ["View", "VIEWS", "as_view", "suggest_view", "mirror_screen", "Match", "Ranking", "rank", "MatchState",
           "chains_for", "extend_to_leaf", "match_to_json", "source_vectors", "source_units", "Branch", "Candidate",
           "Hierarchy", "SourceShape", "hierarchy_for", "simplify_source", "frame_positions",
           "character_positions", "match_pairs_for_replay", "bindable_pairs", "source_view_for",
           "path_direction", "bindable_branches", "bound_target_joints", "candidate_count_phrase"]


def frame_positions(clip, frame: int) -> np.ndarray:
    """World joint positions (J, 3) of one clip frame (the clip's own positions where it has them)."""
    if not 0 <= frame < clip.frame_count:
        raise UserError(f"frame {frame} is outside the clip's 0…{clip.frame_count - 1}")
    if clip.world_positions is not None:
        return np.asarray(clip.world_positions[frame], np.float64)
    pos, _ = forward_kinematics(clip.skeleton, None, clip.local_rotations[frame], clip.local_translations[frame])
    return np.asarray(pos, np.float64)


def character_positions(character) -> np.ndarray:
    """World joint positions (J, 3) of a character in its modeling pose (no animation)."""
    pos, _ = forward_kinematics(character.skeleton, character.modeling)
    return np.asarray(pos, np.float64)


def source_view_for(device_view, source_view="device", mirror: bool | None = None, forward=None, view=None):
    """(source view or None, mirror) of a source: ``source_view`` "device" looks from the
    device's natural view (``Topology.view``, ``clip.meta["view"]``: a Leap hand from above)
    where it has one, else from the target's view (None); "same" always from the target's view;
    anything :func:`as_view` takes names one. A source seen from its natural view is seen as its
    performer sees it, so it is not mirrored unless ``mirror`` says so; otherwise ``mirror``
    None decides from the device's forward axis (:func:`needs_mirror`)."""
    if isinstance(source_view, str) and source_view.strip().lower() == "device":
        sv = None if device_view is None else as_view(device_view)
        natural = sv is not None
    elif isinstance(source_view, str) and source_view.strip().lower() == "same" or source_view is None:
        sv, natural = None, False
    else:
        sv, natural = as_view(source_view), False
    if mirror is None:
        mirror = False if natural else needs_mirror(forward, view if sv is None else sv)
    return sv, bool(mirror)


def match_pairs_for_replay(clip, character, k: int, strategy: str = "stop", frame: int = 0,
                           view=None, source_joints=None, mirror: bool | None = None,
                           source_view="device") -> list[tuple[list[str], list[str]]]:
    """The chain pairs of the k-th match of a clip frame on a character (``animesh replay
    --match K``; ``mirror`` as in :func:`rank`, None: see :func:`source_view_for`, which also
    says what ``source_view`` takes). The first frame in which the source is seen is used when
    ``frame`` shows none of it. Every chain must run parent→child in its skeleton to be bound;
    a match whose chain runs up the hierarchy is refused with the reason."""
    sv, mirror = source_view_for(clip.meta.get("view"), source_view, mirror, clip.meta.get("forward"), view)
    src_sk, tgt_sk = clip.skeleton, character.skeleton
    state = MatchState(tgt_sk.parent, character_positions(character), src_sk.parent,
                       target_names=tgt_sk.names, source_names=src_sk.names,
                       source_joints=source_joints, view=view, top=max(int(k) + 1, 1), mirror=mirror,
                       source_view=sv)
    if clip.world_positions is not None and frame == 0:
        seen = np.isfinite(clip.world_positions).all(axis=2).sum(axis=1) >= 2
        frame = int(np.argmax(seen)) if seen.any() else 0
    state.rank_frame(frame_positions(clip, frame))
    if not 0 <= k < len(state.matches):
        raise UserError(f"--match {k}: {candidate_count_phrase(len(state.matches))}"
                        + (f" (--match 0…{len(state.matches) - 1})" if state.matches else "")
                        + ("" if state.matches or state.ranking is None or not state.ranking.notes
                           else f"; {state.ranking.notes[-1]}"))
    return bindable_pairs(state.selection_chains(state.matches[k], strategy), tgt_sk)


def candidate_count_phrase(n: int) -> str:
    """'there is only 1 candidate', 'there are only 3 candidates', 'there are no candidates'."""
    if n == 0:
        return "there are no candidates"
    return "there is only 1 candidate" if n == 1 else f"there are only {n} candidates"


def bindable_pairs(pairs, target_skeleton) -> list[tuple[list[str], list[str]]]:
    """The chain pairs of a selection as they are bound: a target chain that starts at a joint
    other bones also leave (the sub-tree root the branches share) starts at its second joint,
    when it has three joints or more. A joint's rotation turns every bone that leaves it, so
    binding the root's bone would turn the whole sub-tree, the other branches, and, at the
    skeleton's root, the whole character; without it the chosen part moves and the rest of the
    sub-tree stays, as Figure 5 has it. The source chain is kept whole (the motion of its first
    bone goes to the target chain's first bone).

    A target chain that runs child→parent is first reversed, and its source chain with it (see
    the module docstring), so every returned target chain runs parent→child."""
    sk = target_skeleton
    out = []
    for s, t in pairs:
        idx, rev = bound_target_joints(sk.parent, [sk.index(n) for n in t])
        out.append((list(s)[::-1] if rev else list(s), [sk.names[i] for i in idx]))
    return out
