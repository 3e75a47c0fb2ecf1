"""How long a child who walks up waits to be chosen: a restless child's stream (arms swinging,
poses held with a sway of 5 cm, steps, quick pumps of the arms over the head) cut at random
rows, as if the child walked in at that moment, sent through the OSCeleton decoder to the
kiosk headless. Each arrival is chosen within the dwell (plus the ranking's few tenths) of
the first pose they hold long enough (or sooner: keeping the same part glowing while the arms
swing chooses it too), never while walking in, no pump is read as the skip gesture, and at
least 8 of the 10 are chosen within 5 s of walking in. The times are printed (``-s``) for
the record."""
from __future__ import annotations

import pytest

from support.kiosk_peer import arrivals
from support.kiosk_runs import events, kiosk_config, run_plan

pytestmark = pytest.mark.slow

ARRIVE = 6.0   # kiosk time the child walks in (the kiosk is up by then)
ENTER = 1.5    # the walk in


def first_hold(v, dwell: float) -> float | None:
    """When the child starts holding a pose at least ``dwell`` + 0.5 s (seconds after arriving)."""
    t = 0.0
    for m in v.moves:
        if m.kind == "hold" and m.seconds >= dwell + 0.5:
            return t
        t += m.seconds
    return None


def test_ten_arrivals_at_random_rows_are_chosen_soon_after_they_hold_still(tmp_path):
    # The measure: a child in the stream is chosen within 5 s of arriving in at least
    # 8 of 10 arrivals at random rows.
    # (The same ten children test_kiosk_arrivals_window sends to the real window as OSCeleton.)
    times = []
    for i, v in enumerate(arrivals(ARRIVE)):
        who = f"child {i + 1}"
        d = tmp_path / str(i)
        cfg = kiosk_config(d)
        hold = first_hold(v, cfg.kiosk.dwell_seconds)
        assert hold is not None and hold < 12.0
        k = run_plan(cfg, [v], seconds=ARRIVE + hold + 6.0)
        k.close()
        sel = [e["t"] - ARRIVE for e in events(d, "select")]
        assert sel, f"{who}: never chosen"
        assert ENTER < sel[0] <= hold + cfg.kiosk.dwell_seconds + 0.7, (who, sel[0], hold)
        assert not events(d, "cycle"), f"{who}: a pump was read as the skip gesture"
        times.append(round(sel[0], 2))
    soon = sum(t <= 5.0 for t in times)
    print("arrival to chosen (s):", times, "within 5 s:", soon, "of", len(times))
    assert soon >= 8, times
