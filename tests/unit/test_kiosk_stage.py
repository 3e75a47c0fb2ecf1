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


LEG = "LeftUpLeg,LeftLeg,LeftFoot,LeftToeBase"


def walker(start: float = 0.0):
    """A visitor who walks (the CMU walk as a source), seen from engine time ``start``."""
    from animesh.devices.bvh import read_bvh
    from animesh.devices.clip_source import ClipSource
    from support.paths import WALK
    source = ClipSource(read_bvh(WALK), start=start)
    source.open()
    return source


def walking_stage(character, people) -> KioskSession:
    s = stage(character, people)
    assert s.execute("stage", {"root_motion": "scale", "half_width": 50.0})["ok"]
    return s


def test_when_the_child_who_walks_the_creature_leaves_the_next_one_walks_it_on_from_there(small_squid):
    import numpy as np

    from animesh.app.session.core import pose_rows

    s = walking_stage(small_squid, {"a": walker(), "b": walker()})
    root = int(s.character.skeleton.roots()[0])
    rest = pose_rows(s)[0][root].copy()
    for p, key, part in (("p1", "a", T0), ("p2", "b", A2)):
        assert s.execute("join", {"performer": p, "person": key})["ok"]
        assert s.execute("take_part", {"performer": p, "pairs": [f"{LEG}={part}"]})["ok"]
    where = []
    for _ in range(240):
        s.step()
        where.append(pose_rows(s)[0][root].copy())
    assert np.linalg.norm((where[-1] - rest)[[0, 2]]) > 0.3  # p1 walked it away
    step = np.abs(np.diff(where, axis=0)).max()
    e = s.execute("leave", {"performer": "p1"})
    assert e["ok"] and e["result"]["travel_to"] == "p2"
    after = []
    for _ in range(240):
        s.step()
        after.append(pose_rows(s)[0][root].copy())
    assert np.abs(after[0] - where[-1]).max() <= 2 * step + 1e-9  # no jump back
    assert np.linalg.norm((after[-1] - after[0])[[0, 2]]) > 0.3  # p2 walks it on
    # The last one to leave: nobody drives, the creature walks back to rest, no jump, always
    # nearer, and there once the glide's time is up.
    from animesh.app.kiosk.stage import HOME_GLIDE_SECONDS
    e = s.execute("leave", {"performer": "p2"})
    assert e["ok"] and "travel_to" not in e["result"]
    left_at = pose_rows(s)[0][root].copy()
    home = []
    for _ in range(int(round(HOME_GLIDE_SECONDS / s.dt)) + 2):
        s.step()
        home.append(np.linalg.norm(pose_rows(s)[0][root] - rest))
    assert home[0] <= np.linalg.norm(left_at - rest) and home[0] > 0.9 * np.linalg.norm(left_at - rest)
    assert all(b <= a + 1e-12 for a, b in zip(home, home[1:]))
    assert home[-1] == pytest.approx(0.0, abs=1e-12)


def test_a_child_who_joins_while_the_creature_walks_home_walks_it_on_from_there(small_squid):
    import numpy as np

    from animesh.app.session.core import pose_rows

    people = {"a": walker()}
    s = walking_stage(small_squid, people)
    root = int(s.character.skeleton.roots()[0])
    rest = pose_rows(s)[0][root].copy()
    assert s.execute("join", {"performer": "p1", "person": "a"})["ok"]
    assert s.execute("take_part", {"performer": "p1", "pairs": [f"{LEG}={T0}"]})["ok"]
    where = []
    for _ in range(240):
        s.step()
        where.append(pose_rows(s)[0][root].copy())
    step = np.abs(np.diff(where, axis=0)).max()
    assert s.execute("leave", {"performer": "p1"})["ok"]
    for _ in range(20):  # part of the way home
        s.step()
    half_way = pose_rows(s)[0][root].copy()
    assert 0 < np.linalg.norm(half_way - rest) < np.linalg.norm(where[-1] - rest)
    people["b"] = walker(start=s.time)  # seen from when they come
    assert s.execute("join", {"performer": "p2", "person": "b"})["ok"]
    assert s.execute("take_part", {"performer": "p2", "pairs": [f"{LEG}={A2}"]})["ok"]
    s.step()
    assert np.abs(pose_rows(s)[0][root] - half_way).max() <= 2 * step + 1e-9  # no jump
