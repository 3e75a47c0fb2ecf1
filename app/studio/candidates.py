"""The matching candidates as the studio shows them: a list that holds still.

The live ranking (systems.matching) reorders its top entries on every frame as the performer
moves; on the squid all eight candidates are arm pairs scoring within a few hundredths of each
other, so the raw order changes every tick. :class:`ShownCandidates` keeps the order it showed
last and lets a candidate move above the one shown over it only when it scores clearly more
(``margin`` × the best score); while ``frozen`` (the pointer over the list, a row held) it
does not change at all. N/P and clicks work on this order, never on the live one.
"""
from __future__ import annotations

REORDER_MARGIN = 0.01  # a candidate overtakes the one above only when it scores 1 % of the best score more


def stable_order(previous: list[str], live: list[dict], margin: float) -> list[dict]:
    """``live`` candidates (dicts with ``key`` and ``score``) ordered as ``previous`` (keys)
    had them, those not shown before after them in live order, then adjacent rows swapped
    while the lower one scores more than ``margin`` above the upper one. The result holds no
    adjacent pair where the lower row beats the upper by more than ``margin``, and keeps any
    order the scores do not clearly contradict."""
    by_key = {c["key"]: c for c in live}
    kept = [by_key[k] for k in previous if k in by_key]
    seen = {c["key"] for c in kept}
    rows = kept + [c for c in live if c["key"] not in seen]
    swapped = True
    while swapped:  # each swap removes one clear inversion, so this ends
        swapped = False
        for i in range(len(rows) - 1):
            if rows[i + 1]["score"] > rows[i]["score"] + margin:
                rows[i], rows[i + 1] = rows[i + 1], rows[i]
                swapped = True
    return rows


class ShownCandidates:
    """The rows the Matching panel shows. ``rows`` (list of candidate dicts, as
    ``Studio.candidates`` gives them, each with ``shown`` = its row number); ``frozen`` while
    the pointer is over the list or a row is held."""

    def __init__(self, margin: float = REORDER_MARGIN) -> None:
        self.margin = float(margin)
        self.rows: list[dict] = []
        self.frozen = False

    def update(self, live: list[dict]) -> list[dict]:
        """Take this frame's live candidates (unless frozen); returns the rows to show."""
        if self.frozen and self.rows:
            return self.rows
        top = max((abs(c["score"]) for c in live), default=0.0)
        rows = stable_order([r["key"] for r in self.rows], live, self.margin * max(top, 1e-9))
        self.rows = [dict(c, shown=k) for k, c in enumerate(rows)]
        return self.rows

    def keys(self) -> list[str]:
        return [r["key"] for r in self.rows]

    def clear(self) -> None:
        self.rows = []
