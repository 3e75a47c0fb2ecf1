"""The matching candidates as the studio lists them (app.studio.candidates): the order holds
while scores tie within the margin, a clear overtake reorders, a frozen list does not change,
and N/P walk the list in the order shown, whatever the live ranking does under it."""
from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as hs

from animesh.app.studio.candidates import ShownCandidates, stable_order


def cands(*scores, keys=None):
    keys = keys or [f"k{i}" for i in range(len(scores))]
    return [{"key": k, "score": s} for k, s in zip(keys, scores)]


def test_ties_within_the_margin_keep_the_order_shown():
    sc = ShownCandidates(margin=0.01)
    first = [r["key"] for r in sc.update(cands(1.999, 1.99, 1.985, 1.98))]
    assert first == ["k0", "k1", "k2", "k3"]
    # the live ranking now has them the other way round, all within 1 % of the best: no change
    live = cands(1.981, 1.99, 1.984, 1.999)
    live.sort(key=lambda c: -c["score"])
    assert [r["key"] for r in sc.update(live)] == first
    assert [r["shown"] for r in sc.rows] == [0, 1, 2, 3]


def test_a_clear_overtake_moves_the_candidate_up_past_each_one_it_clearly_beats():
    sc = ShownCandidates(margin=0.01)
    sc.update(cands(1.99, 1.98, 1.97, 1.5))
    # k3 beats k2 by 0.015, under the margin (1 % of the best score, 0.0199): it stays below
    live = cands(1.99, 1.98, 1.97, 1.985)
    assert [r["key"] for r in sc.update(live)] == ["k0", "k1", "k2", "k3"]
    live = cands(1.90, 1.98, 1.97, 1.999)  # k3 beats k2 and k0 clearly, k1 only by 0.019
    assert [r["key"] for r in sc.update(live)] == ["k1", "k3", "k2", "k0"]


def test_frozen_rows_do_not_change_and_dropped_or_new_candidates_follow_when_thawed():
    sc = ShownCandidates(margin=0.01)
    sc.update(cands(2.0, 1.9, 1.8))
    sc.frozen = True
    assert [r["key"] for r in sc.update(cands(0.5, 1.9, 3.0, keys=["k0", "k9", "k2"]))] == ["k0", "k1", "k2"]
    sc.frozen = False
    # k1 left the top; k9 is new (it comes in below the kept ones, then climbs what it beats)
    assert [r["key"] for r in sc.update(cands(0.5, 1.9, 3.0, keys=["k0", "k9", "k2"]))] == ["k2", "k9", "k0"]


@settings(max_examples=200, deadline=None)
@given(hs.lists(hs.floats(0, 3, allow_nan=False), min_size=0, max_size=10),
       hs.permutations(list(range(10))), hs.floats(0, 0.2))
def test_the_order_is_a_permutation_with_no_clear_inversion_between_neighbours(scores, perm, margin):
    live = cands(*scores)
    previous = [f"k{i}" for i in perm]
    rows = stable_order(previous, live, margin)
    assert sorted(r["key"] for r in rows) == sorted(c["key"] for c in live)
    for a, b in zip(rows, rows[1:]):
        assert not b["score"] > a["score"] + margin
    # with a margin larger than every difference the previous order stands
    if scores:
        kept = stable_order(previous, live, 10.0)
        assert [r["key"] for r in kept] == [k for k in previous if k in {c["key"] for c in live}]
