"""The kiosk headless on simulated visitors: an OSCeleton bridge's decoder fed the
children's datagrams on the kiosk's clock, the creature sessions, the rules, the state log —
no socket (the loopback tests are tests/integration/test_kiosk_screens.py)."""
from __future__ import annotations

import os

import numpy as np
import pytest

from animesh.app.kiosk.kiosk import Kiosk
from animesh.app.kiosk.replay import read_session_log
from animesh.app.kiosk.visitors import Move, Visitor, VisitPlan, plan_visits
from animesh.app.session.core import pose_rows
from animesh.benchmarks.bench_kiosk import soak
from animesh.scenes.project import open_project
from support.kiosk_runs import child, events, hold_start, kiosk_config, run_plan, screens

pytestmark = pytest.mark.slow

TENTACLES = {"tentacle0_11", "tentacle1_11"}


@pytest.mark.parametrize("pose, part", [("wide", TENTACLES), ("up", {"fin_l", "fin_r"}), ("down", "arms")])
def test_holding_still_selects_the_part_the_pose_matches(tmp_path, pose, part):
    # Rotations alone: nothing outside the part moves (a child's sway would walk the creature).
    cfg = kiosk_config(tmp_path, stage={"root_motion": "off"})
    v = child(1, 6.0, pose, play=3.0)
    seen, held = [], set()

    def watch(k):
        s = k.stages[0].session
        if k.now > v.arrive:
            seen.append((k.now, pose_rows(s)[0].copy()))
        if "p1" in s.performers and s.performers["p1"].claimed:
            held.update(s.performers["p1"].claimed)
    k = run_plan(cfg, [v], seconds=11.0, on_frame=watch)
    try:
        sel = events(tmp_path, "select")
        assert len(sel) == 1
        chosen = set(sel[0]["part"])
        if part == "arms":
            assert all(n.startswith("arm") for n in chosen) and len(chosen) == 2  # two hanging arms
        else:
            assert chosen == part
        # The dwell: it took the child holding still for dwell_seconds, and no longer than the hold.
        waited = sel[0]["t"] - hold_start(v)
        # (a walk that eases to a stop is still a little before the hold begins; the joints are
        # smoothed, so a new pose settles a few tenths after it is taken)
        assert cfg.kiosk.dwell_seconds - 0.15 <= waited <= cfg.kiosk.dwell_seconds + 0.6
        # Live transfer: the chosen part moves with the child's play; nothing outside it does
        # (the creature's takes paused when it woke).
        sk = k.stages[0].session.character.skeleton
        link = k.stages[0].session.link_of("p1")
        assert link is not None and {t[-1] for t in link.targets} == chosen
        play = np.stack([p for t, p in seen if sel[0]["t"] + 0.5 < t < v.leave - 1.6])
        span = np.ptp(play, axis=0).max(axis=1)
        inside = sorted(held)
        outside = [j for j in range(sk.joint_count) if j not in held]
        assert span[inside].max() > 0.05 and span[outside].max() < 1e-9
    finally:
        k.close()


def test_the_cycle_gesture_skips_the_highlighted_part(tmp_path):
    cfg = kiosk_config(tmp_path)
    v = child(1, 6.0, "up", cycle=True, play=2.0)
    k = run_plan(cfg, [v], seconds=13.0)
    k.close()
    cyc, sel = events(tmp_path, "cycle"), events(tmp_path, "select")
    assert len(cyc) == 1 and set(cyc[0]["skipped"]) == {"fin_l", "fin_r"}   # arms up: the fins, skipped
    assert len(sel) == 1 and set(sel[0]["part"]) != {"fin_l", "fin_r"} and sel[0]["t"] > cyc[0]["t"]


@pytest.mark.parametrize("steady", [None, 0.0])
def test_a_child_who_never_keeps_still_gets_the_part_they_keep_showing(tmp_path, steady):
    # Arms swinging about a T from the moment they stop walking, never held still: the part the
    # pose keeps highlighted (the tentacles) is theirs after steady_seconds; with
    # steady_seconds = 0 only holding still selects, and nothing is chosen while they swing.
    cfg = kiosk_config(tmp_path, kiosk={} if steady is None else {"steady_seconds": steady})
    v = Visitor(1, 6.0, [Move("enter", 1.5), Move("play", 5.0, pose="wide"), Move("leave", 1.5)], z=2.2,
                height=1.25, seed=31, sway=0.05)
    k = run_plan(cfg, [v], seconds=14.0)
    k.close()
    sel = events(tmp_path, "select")
    if steady == 0.0:
        assert not sel and events(tmp_path, "join")
        return
    assert len(sel) == 1 and set(sel[0]["part"]) == TENTACLES
    stopped = v.arrive + 1.5
    assert cfg.kiosk.steady_seconds <= sel[0]["t"] - stopped <= cfg.kiosk.steady_seconds + 0.8


def test_two_children_get_parts_of_their_own_in_their_own_colours(tmp_path):
    cfg = kiosk_config(tmp_path)
    a, b = child(1, 6.0, "wide", play=8.0, x=-0.5), child(2, 9.0, "down", play=4.0, x=0.5)
    held = {}

    def watch(k):
        st = k.stages[0].session
        if len(st.performers) == 2 and all(s.claimed for s in st.performers.values()):
            held.update({p: set(s.claimed) for p, s in st.performers.items()})
    k = run_plan(cfg, [a, b], seconds=20.0, on_frame=watch)
    k.close()
    joins = events(tmp_path, "join")
    assert [j["performer"] for j in joins] == ["p1", "p2"] and joins[0]["colour"] != joins[1]["colour"]
    sel = {e["performer"]: set(e["part"]) for e in events(tmp_path, "select")}
    assert sel["p1"] == TENTACLES and all(n.startswith("arm") for n in sel["p2"])
    assert len(held) == 2 and not (held["p1"] & held["p2"])  # disjoint, everything below included
    assert "together" in screens(tmp_path)


def test_a_child_who_leaves_frees_the_part_and_attract_mode_comes_back(tmp_path):
    cfg = kiosk_config(tmp_path, kiosk={"grace_seconds": 1.0, "attract_after_seconds": 3.0})
    v = child(1, 6.0, "wide", play=2.0)
    k = run_plan(cfg, [v], seconds=20.0)
    try:
        s = k.stages[0].session
        assert not s.performers and s.link_of("p1") is None
        leave = events(tmp_path, "leave")[0]
        assert v.leave + 1.0 - 0.05 <= leave["t"] <= v.leave + 1.0 + 0.1  # the grace period, not before
        assert screens(tmp_path) == ["attract", "choosing", "performing", "waiting", "attract"]
        back = [e for e in events(tmp_path, "screen") if e["screen"] == "attract"][-1]
        assert back["t"] == pytest.approx(leave["t"] + 3.0, abs=0.05)
        assert events(tmp_path, "visit_end")[0]["visits"] == 1
        # Nothing about the child is kept: no take, no file but the logs and the run record.
        assert len(s.character.takes) == s.own_takes == 1
        assert sorted(os.listdir(tmp_path)) == ["kiosk-sessions.jsonl", "kiosk-state.jsonl", "kiosk.log", "run.json"]
    finally:
        k.close()


def test_with_recording_allowed_only_takes_are_kept_and_attract_plays_them(tmp_path):
    cfg = kiosk_config(tmp_path, kiosk={"record": True, "keep_takes": 1, "grace_seconds": 1.0,
                                        "attract_after_seconds": 2.0})
    kids = [child(1, 6.0, "wide", play=3.0), child(2, 25.0, "down", play=3.0)]
    k = run_plan(cfg, kids, seconds=40.0)
    try:
        s = k.stages[0].session
        takes = events(tmp_path, "take")
        assert len(takes) == 2 and all(t["seconds"] > 2.0 for t in takes)
        # keep_takes = 1: back in attract mode, the walk and the newest visitor take remain.
        assert len(s.character.takes) == 2 and s.character.takes[1].part.startswith("arm")
        assert s.timeline.loop and s.timeline.playing
        ch, log = open_project(tmp_path / "takes" / "squid.animesh")
        assert len(ch.takes) >= 2
        kinds = {f.rsplit(".", 1)[-1] for _, _, fs in os.walk(tmp_path) for f in fs}
        assert "mcap" not in kinds  # takes only, never raw capture
    finally:
        k.close()
    # The next start plays the saved takes.
    k2 = Kiosk(cfg, plan=VisitPlan([], [], 10.0), window=False, draw=False, status=False, watchdog=False,
               stderr=False)
    try:
        assert len(k2.stages[0].session.character.takes) >= 2 and k2.stages[0].session.own_takes == 1
    finally:
        k2.close()


def test_nan_floods_give_a_hint_not_a_screen_and_a_dead_bridge_takes_a_nap(tmp_path):
    cfg = kiosk_config(tmp_path)
    v = child(1, 6.0, "wide", play=3.0, extra=(Move("nan", 2.5), Move("play", 2.0, pose="wide"),
                                                Move("hold", 14.0, pose="wide")))
    outage = (20.0, 6.0)  # the bridge stops while the child stands mid-view
    k = run_plan(cfg, [v], outages=[outage], seconds=32.0)
    k.close()
    shown = events(tmp_path, "screen")
    names = [e["screen"] for e in shown]
    # Mid-performance the creature stays on screen: the child gets a hint at the edge.
    hint = next(e for e in events(tmp_path, "hint") if e["hint"] != "none")
    flood = v.arrive + 1.5 + 0.6 + 2.6 + 3.0
    assert hint["hint"] == "poor"
    assert flood + cfg.kiosk.come_closer_after_seconds - 0.05 <= hint["t"] <= flood + 1.2
    assert not any(e["screen"] == "come_closer" and flood <= e["t"] <= flood + 2.5 for e in shown)
    back = next(e for e in events(tmp_path, "hint") if e["t"] > hint["t"])
    assert back["hint"] == "none" and back["t"] <= flood + 2.5 + 0.5  # tracked again: the hint goes
    nap = next(e for e in shown if e["screen"] == "nap")
    assert nap["t"] == pytest.approx(outage[0] + cfg.devices[0].nap_after_seconds, abs=0.1)
    assert "silent" in nap["reason"]
    after = names[names.index("nap") + 1]
    assert after == "choosing"  # the bridge is back: the child is a new performer (a new user id)
    assert next(e for e in shown if e["t"] > nap["t"])["t"] == pytest.approx(sum(outage), abs=0.1)


def test_the_session_log_replays_to_the_same_poses(tmp_path):
    a = kiosk_config(tmp_path / "a")
    plan = plan_visits(150.0, seed=3)
    k = Kiosk(a, plan=plan, window=False, draw=False, status=False, watchdog=False, stderr=False)
    k.run_simulated(140.0)
    want = {st.name: st.session.poses_sha256() for st in k.stages}
    joined = k.director.visitors
    k.close()
    assert joined >= 2
    entries = read_session_log(tmp_path / "a" / "kiosk-sessions.jsonl")
    assert {e["do"] for e in entries["squid"]} >= {"join", "take_part", "leave", "seek", "play", "pause"}
    b = kiosk_config(tmp_path / "b")
    k2 = Kiosk(b, plan=plan_visits(150.0, seed=3), window=False, draw=False, status=False, watchdog=False,
               stderr=False, replay=entries)
    k2.run_simulated(140.0)
    got = {st.name: st.session.poses_sha256() for st in k2.stages}
    assert k2.director.done() and k2.director.mismatches == 0
    k2.close()
    assert got == want


def test_the_status_snapshot_says_what_a_technician_needs(tmp_path):
    cfg = kiosk_config(tmp_path)
    k = run_plan(cfg, [child(1, 6.0, "wide", play=10.0)], seconds=9.0)
    try:
        snap = k.snapshot()
        assert snap["screen"] == "performing" and snap["visitors_today"] == 1
        assert snap["performers"][0]["part"] == sorted(TENTACLES) and snap["performers"][0]["state"] == "performing"
        assert snap["devices"][0]["state"] in ("live", "stalled") and snap["devices"][0]["people"] == 1
        for key in ("uptime_s", "visits_today", "faults", "last_restart", "restarts", "logs", "log_bound_bytes"):
            assert key in snap
    finally:
        k.close()


def test_nobody_in_view_is_idle_with_a_reason_not_lost(tmp_path):
    cfg = kiosk_config(tmp_path)
    seen = []
    k = run_plan(cfg, [child(1, 10.0, "wide", play=2.0)], seconds=24.0,
                 on_frame=lambda k: seen.append((k.now, k.routes[0].state())))
    k.close()
    states = [d["state"] for _, d in seen]
    before = [d for t, d in seen if t < 10.0]
    assert before and all(d["state"] == "idle" and "nobody in view" in d["reason"] for d in before)
    assert "live" in states and states[-1] == "idle"  # the child came, then left
    assert "lost" not in states
    assert all(d["reason"] for _, d in seen if d["state"] != "live")  # every other state says why


def test_two_minutes_of_visitors_soak(tmp_path):
    """CI's version of the soak benchmark: every assertion of the 2-hour figure but memory."""
    out = soak(120.0, state_dir=str(tmp_path), outage_every=60.0, gap=(4.0, 12.0), max_bytes=20_000)
    assert out["kiosk_soak_restarts_needed"] == 0
    assert out["kiosk_soak_logs_within_bound"], out["kiosk_soak_log_bytes"]
    assert out["kiosk_soak_visits_started"] >= 1
    assert out["kiosk_soak_visits_back_to_attract"] == out["kiosk_soak_visits_started"]
    assert not out["kiosk_soak_visit_open_at_end"] and out["kiosk_soak_final_screen"] == "attract"
    assert out["kiosk_soak_command_errors"] == 0
    assert out["kiosk_soak_screens"]["nap"] >= 1  # the outages happened, and the kiosk came back


def test_a_leap_hand_wakes_a_creature_and_a_route_that_ends_comes_back(tmp_path, data_dir):
    """A one-body device: a real Leap recording (a hand waving, about 1 s) as the route. The
    hand wakes the squid; when the recording ends the device is gone (nap), and it is opened
    again, for ever, every reconnect_seconds."""
    wave = data_dir / "leap" / "leapjs-playback_wave.json"
    cfg = kiosk_config(tmp_path, kiosk={"grace_seconds": 0.5},
                       device=[{"route": f"leap-playback:{wave}", "nap_after_seconds": 1.0,
                                "reconnect_seconds": 3.0}],
                       creature=[{"drive": {"hands": ["*"]}}])
    k = Kiosk(cfg, window=False, draw=False, status=False, watchdog=False, stderr=False)
    try:
        k.run_simulated(9.0)
        joins = events(tmp_path, "join")
        assert len(joins) >= 3 and joins[0]["person"] == "0:body"   # again and again: the device came back
        assert joins[2]["t"] - joins[1]["t"] == pytest.approx(3.0, abs=0.6)
        shown = screens(tmp_path)
        assert shown[0] == "choosing" and "nap" in shown  # a hand in view from the start
        assert k.routes[0].reopens >= 2
    finally:
        k.close()


def test_with_two_creatures_each_child_wakes_the_free_one(tmp_path, data_dir):
    """The Fox (a glTF character without default bindings: its attract take is the walk bound
    by the best match) beside the squid; the second child gets the creature nobody plays."""
    cfg = kiosk_config(tmp_path, creature=[{"target": "squid"}, {"target": str(data_dir / "gltf" / "Fox.glb")}])
    k = run_plan(cfg, [child(1, 6.0, "wide", play=6.0, x=-0.5), child(2, 7.0, "down", play=6.0, x=0.5)],
                 seconds=12.0)
    try:
        assert [st.name for st in k.stages] == ["squid", "Fox"]
        assert all(st.session.own_takes == 1 for st in k.stages)  # each made its attract take
        joins = {e["performer"]: e["creature"] for e in events(tmp_path, "join")}
        assert joins == {"p1": "squid", "p2": "Fox"}
        sel = {e["performer"]: e for e in events(tmp_path, "select")}
        assert sel["p2"]["creature"] == "Fox" and all(n.startswith("b_") for n in sel["p2"]["part"])
        assert [st.session.next_tick for st in k.stages][0] == k.stages[1].session.next_tick  # in step
    finally:
        k.close()


def test_too_far_mid_play_is_a_hint_at_the_edge_and_the_creature_stays(tmp_path):
    cfg = kiosk_config(tmp_path)
    v = child(1, 6.0, "wide", play=2.0, x=-0.5,
              extra=(Move("step", 0.8, dz=2.2), Move("play", 4.0, pose="wide"), Move("step", 0.8, dz=-2.2),
                     Move("play", 2.0, pose="wide")))
    shots = []

    def watch(k):
        perf = next(iter(k.director.performers.values()), None)
        if perf is not None and perf.hint == "far" and not shots:
            k.draw_next()
            shots.append(None)
        elif shots and shots[-1] is None and k.display.frame is not None:
            shots[-1] = (k.director.screen, k.display.frame.copy())
    k = run_plan(cfg, [v], seconds=24.0, on_frame=watch, draw=True)
    k.close()
    hints = [e for e in events(tmp_path, "hint")]
    back = v.arrive + 1.5 + 0.6 + 2.6 + 2.0  # when the step back begins
    assert hints[0]["hint"] == "far" and back < hints[0]["t"] < back + 0.8 + 1.0 + 0.5   # past 4 m for a second
    assert hints[1]["hint"] == "none" and hints[1]["t"] < back + 0.8 + 4.0 + 0.8
    assert "come_closer" not in screens(tmp_path)
    # The child played on to the end: no leave until they walked out.
    leave = [e["t"] for e in events(tmp_path, "leave")]
    assert len(leave) == 1 and leave[0] >= v.leave - 1.6
    screen, frame = shots[0]
    assert screen == "performing"
    h, w, _ = frame.shape
    edge = frame[int(0.88 * h):]
    orange = (np.abs(edge.astype(int) - [255, 140, 60]).max(axis=2) <= 40)
    assert orange[:, : w // 2].sum() > 100 and orange[:, w // 2:].sum() < 10   # under the child, on the left
