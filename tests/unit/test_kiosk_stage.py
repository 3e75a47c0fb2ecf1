"""A creature several children drive at once: the KioskSession's commands — one
source per performer, parts that never overlap, the logged commands — and the small pieces
added to the Session and the match system for it, which change nothing for anyone else."""
from __future__ import annotations

import pytest

from animesh.app.kiosk.stage import KIOSK_COMMANDS, KioskSession
from animesh.app.session.core import Session
from animesh.app.session.script import COMMANDS, check_command, parse_script
from animesh.benchmarks.bench_session import WavingPerformer
from animesh.devices.joint_sets import arm_chains
from animesh.engine.errors import UserError
from animesh.systems import match_system as ms
from animesh.systems.editing.log import EditLog

T0 = ",".join(f"tentacle0_{k}" for k in range(1, 12))
T1 = ",".join(f"tentacle1_{k}" for k in range(1, 12))
A2 = ",".join(f"arm2_{k}" for k in range(1, 9))
MANTLE = "mantle,mantle_1,mantle_2"


def stage(character, people) -> KioskSession:
    s = KioskSession(lambda key: people[key], name="squid")
    s.open_log(EditLog(character))
    return s


def test_the_kiosk_commands_extend_the_session_and_the_base_is_unchanged():
    assert set(COMMANDS) < set(KIOSK_COMMANDS) and "join" not in COMMANDS
    assert Session.commands is COMMANDS
    e = Session().execute("join", {"performer": "p1", "person": "x"})
    assert not e["ok"] and "unknown command 'join'" in e["error"]
    check_command("join", {"performer": "p1", "person": "x"}, commands=KIOSK_COMMANDS)
    with pytest.raises(UserError, match="join has no argument 'who'"):
        check_command("join", {"performer": "p1", "person": "x", "who": 1}, commands=KIOSK_COMMANDS)
    with pytest.raises(UserError, match="unknown command 'join'"):
        parse_script([{"t": 0, "do": "join", "performer": "p1", "person": "x"}])
    assert parse_script([{"t": 0, "do": "leave", "performer": "p1"}], commands=KIOSK_COMMANDS)[0].do == "leave"


def test_two_performers_drive_disjoint_parts_through_their_own_sources(small_squid):
    people = {"a": WavingPerformer(), "b": WavingPerformer()}
    s = stage(small_squid, people)
    (left, right), = arm_chains(people["a"].topology)[:1]
    L, R = ",".join(left), ",".join(right)
    for p, key in (("p1", "a"), ("p2", "b")):
        assert s.execute("join", {"performer": p, "person": key})["ok"]
    assert not s.execute("join", {"performer": "p3", "person": "nobody"})["ok"]
    e = s.execute("take_part", {"performer": "p1", "pairs": [f"{L}={T0}", f"{R}={T1}"]})
    assert e["ok"], e
    # The mantle carries the tentacles: p2 may not take it, nor a tentacle; an arm is free.
    for pairs in ([f"{L}={MANTLE}"], [f"{L}={T0}"]):
        e = s.execute("take_part", {"performer": "p2", "pairs": pairs})
        assert not e["ok"] and "another performer's" in e["error"]
    assert s.execute("take_part", {"performer": "p2", "pairs": [f"{L}={A2}"]})["ok"]
    assert not (s.performers["p1"].claimed & s.performers["p2"].claimed)
    for _ in range(240):
        s.step()
    links = [s.link_of(p) for p in ("p1", "p2")]
    assert all(link is not None and link.consumed > 0 for link in links)  # each fed by its own source
    assert links[0].source != links[1].source
    e = s.execute("leave", {"performer": "p1"})
    assert e["ok"] and e["result"]["released"] == ["tentacle0_1..tentacle0_11", "tentacle1_1..tentacle1_11"]
    assert s.link_of("p1") is None and s.execute("take_part", {"performer": "p2", "pairs": [f"{R}={T1}"]})["ok"]
    assert [x["do"] for x in s.entries][-3:] == ["take_part", "leave", "take_part"]  # every action is logged


def test_each_performer_ranks_on_their_own_without_the_worlds_matching(small_squid):
    people = {"a": WavingPerformer(), "b": WavingPerformer()}
    s = stage(small_squid, people)
    for p, key in (("p1", "a"), ("p2", "b")):
        s.execute("join", {"performer": p, "person": key})
    for _ in range(12):
        s.step()
    states = [ms.LiveMatch(s.world, s.performers[p].se, s.ce, top=4) for p in ("p1", "p2")]
    s.step()
    assert all(ms.rank_newest(s.world, st) is not None for st in states)
    assert all(st.matches for st in states)
    assert s.world.resource(ms.RESOURCE) is None and s.world.resource(ms.RESULTS) is None


def test_keep_takes_keeps_the_newest_visitor_takes_one_after_another(small_squid):
    people = {"a": WavingPerformer()}
    s = stage(small_squid, people)
    (left, _), = arm_chains(people["a"].topology)[:1]
    s.execute("join", {"performer": "p1", "person": "a"})
    s.execute("take_part", {"performer": "p1", "pairs": [f"{','.join(left)}={T0}"]})
    for k in range(3):
        assert s.execute("record_part", {"performer": "p1"})["ok"]
        for _ in range(60 + 30 * k):
            s.step()
        assert s.execute("record_stop")["ok"]
    durations = [t.duration for t in s.character.takes]
    assert not s.execute("keep_takes", {"count": 1})["ok"]  # not while someone performs
    s.execute("leave", {"performer": "p1"})
    e = s.execute("keep_takes", {"count": 2})
    assert e["ok"] and e["result"] == {"takes": 2, "dropped": 1}
    kept = s.character.takes
    assert [t.duration for t in kept] == durations[1:]
    assert kept[0].start == 0.0 and kept[1].start == pytest.approx(kept[0].duration + 0.5)
    assert len(s.log.ops) == 2  # the edit log starts afresh: memory stays bounded
