"""Matching in the loop: the CMU walk, replayed as a live source, is ranked against
the squid every tick; cycling moves the cursor; selecting binds the chains and the chosen part
starts to move; a manual selection replaces the link."""
from __future__ import annotations

import re

import numpy as np
import pytest

from animesh.devices.clip_source import ClipSource
from animesh.engine.clock import DEFAULT_DT
from animesh.engine.errors import UserError
from animesh.systems import match_system as ms
from animesh.systems import puppet
from animesh.systems.layout import spawn_character


def _world(character, clip, top=6):
    sched = puppet.puppet_schedule(with_skin=False)
    ms.add_matching(sched)
    world, loop = puppet.make_world(dt=DEFAULT_DT, schedule=sched)
    ce = spawn_character(world, character)
    source = ClipSource(clip)
    se = world.spawn(objects={"source": source})
    world.apply_commands()
    source.open()
    state = ms.start_matching(world, se, ce, top=top)
    return world, loop, state, se, ce


def _reach(world, ce, names, arm):
    """Base-to-tip distance of an arm: changes only when the arm itself bends."""
    rows = world.table("joints").rows(ce)
    wp = world.table("joints").columns["world_pos"][rows]
    return float(np.linalg.norm(wp[names.index(f"{arm}_8")] - wp[names.index(f"{arm}_0")]))


def test_matching_live_on_the_walk_ranks_cycles_selects_and_drives(small_squid, walk_clip):
    world, loop, state, se, ce = _world(small_squid, walk_clip)
    names = small_squid.skeleton.names
    clock = loop.clock
    seen = []
    loop.frame(0.0)
    for i in range(60):
        res = world.resource(ms.RESULTS)
        assert res is not None and res.time == pytest.approx(clock.time), f"no results at tick {clock.tick}"
        assert len(res.matches) == 6 and res.count == 49
        assert [m.rank for m in res.matches] == list(range(6))
        seen.append(res.t_device)
        loop.frame(DEFAULT_DT)
    # One frame of the 120 Hz walk per 120 Hz tick: every tick ranked a newer frame.
    assert np.all(np.diff(seen) > 0)
    assert world.get("link", se) is None       # nothing bound yet: the squid holds still
    before = {a: _reach(world, ce, names, f"arm{a}") for a in range(8)}

    # The cursor stays on the entry it was on while that stays in the top k.
    res = world.resource(ms.RESULTS)
    first = ms.cycle(world, 0)
    assert first is res.matches[res.cursor]
    at = res.cursor
    second = ms.cycle(world, +1)
    assert second.key() != first.key() and res.cursor == (at + 1) % 6
    assert second is res.matches[(at + 1) % 6]
    assert ms.cycle(world, -1).key() == first.key()
    ms.cycle(world, +1)
    loop.frame(DEFAULT_DT)                     # a new frame: the cursor stays on its entry
    assert state.current.key() == second.key()

    chosen = state.selection_chains(state.current, "stop")
    link = ms.select(world, "stop")
    assert world.get("link", se) is link and not state.active
    # Bound from the arms' first joints: the crown's root bone would turn the whole squid.
    assert [t[1:] for _, t in chosen] == link.targets and all(t[0] == "mantle" for _, t in chosen)
    arms = {t[0].rsplit("_", 1)[0] for t in link.targets}
    assert len(arms) == 2 and all(a.startswith("arm") for a in arms)
    reach = {a: [] for a in range(8)}
    rows = world.table("joints").rows(ce)
    tentacles = [i for i, n in enumerate(names) if n.startswith("tentacle")]
    held = world.table("joints").columns["world_pos"][rows][tentacles].copy()
    for _ in range(240):
        loop.frame(DEFAULT_DT)
        for a in range(8):
            reach[a].append(_reach(world, ce, names, f"arm{a}"))
        # The rest of the squid holds still: nothing turns the mantle.
        np.testing.assert_allclose(world.table("joints").columns["world_pos"][rows][tentacles], held, atol=1e-9)
    for a in range(8):
        r = np.array(reach[a])
        if f"arm{a}" in arms:
            assert np.ptp(r) > 0.02, f"arm{a} was selected but does not bend"
        else:
            np.testing.assert_allclose(r, before[a], atol=1e-9)   # carried rigidly, unbent
    assert link.consumed >= 240

    tel = loop.schedule.telemetry.series("match")
    stats = ms.tick_stats(state)
    frame = loop.schedule.telemetry.series("frame")
    print(f"\nmatch system, CMU walk (31 joints) on the squid ({len(names)} joints, 49 entries): "
          f"ranking p50 {stats['p50_ms']:.3f} ms, p99 {stats['p99_ms']:.3f} ms over {stats['n']} ticks; "
          f"system incl. idle ticks p50 {np.median(tel) * 1e3:.3f} ms; whole frame p50 "
          f"{np.median(frame) * 1e3:.3f} ms")


def test_manual_override_replaces_the_link_and_extend_reaches_the_leaf(small_squid, walk_clip):
    world, loop, state, se, ce = _world(small_squid, walk_clip)
    names = small_squid.skeleton.names
    for _ in range(3):
        loop.frame(DEFAULT_DT)
    ext = state.selection_chains(state.current, "extend")
    stop = state.selection_chains(state.current, "stop")
    # The arms are chains already: extending to the leaf changes nothing there.
    assert ext == stop and all(t[-1].endswith("_8") for _, t in ext)
    ms.select(world, "extend", stop=False)
    assert state.active
    first = world.get("link", se)
    chosen = {t[0].rsplit("_", 1)[0] for t in first.targets}
    pairs = [(["LeftArm", "LeftForeArm", "LeftHand"], [f"tentacle0_{k}" for k in range(12)])]
    link = ms.select_pairs(world, pairs)
    assert world.get("link", se) is link and link is not first and link.targets == [pairs[0][1]]
    assert [c.target_joints for c in link.bound] == [pairs[0][1]]   # the old link's chains left with it
    tip = []
    rest = {a: _reach(world, ce, names, a) for a in chosen}
    for _ in range(120):
        loop.frame(DEFAULT_DT)
        tip.append(world.table("joints").columns["world_pos"][world.table("joints").rows(ce)][names.index("tentacle0_11")].copy())
    assert np.ptp(np.array(tip), axis=0).max() > 0.05         # the tentacle follows the arm
    # The arms of the replaced link no longer bend.
    for a in chosen:
        assert _reach(world, ce, names, a) == pytest.approx(rest[a], abs=1e-9)
    with pytest.raises(UserError, match="target chain"):
        ms.select_pairs(world, [(["LeftArm", "LeftForeArm"], ["tentacle0_3", "tentacle0_1"])])


def test_matching_off_publishes_nothing_and_bad_calls_say_why(small_squid, walk_clip):
    world, loop, state, se, ce = _world(small_squid, walk_clip)
    with pytest.raises(UserError, match="no candidate"):
        ms.select(world)                       # nothing ranked yet
    ms.stop_matching(world)
    for _ in range(5):
        loop.frame(DEFAULT_DT)
    assert world.resource(ms.RESULTS) is None
    state.active = True
    loop.frame(DEFAULT_DT)
    assert world.resource(ms.RESULTS).matches
    with pytest.raises(UserError, match="no source"):
        ms.start_matching(world, ce, ce)


def test_demo_match_binds_the_chosen_candidate_and_says_which(run_cli, tmp_path):
    import json
    rc, out, err = run_cli("demo", "--headless", "--seconds", "0.5", "--vertices", "2000", "--out", tmp_path,
                           "--match", "0", timeout=300)
    assert rc == 0, err
    line = next(l for l in out.splitlines() if l.startswith("--match 0 chose:"))
    tel = json.loads((tmp_path / "telemetry.json").read_text())
    bound = [b["target"] for b in tel["bindings"]]
    assert len(bound) == 2 and all(t[0].startswith("arm") for t in bound)
    for t in bound:
        assert f"{t[0]}..{t[-1]}" in line
    rc, out, err = run_cli("demo", "--headless", "--seconds", "0.5", "--vertices", "2000", "--out", tmp_path,
                           "--match", "4000")
    said = re.search(r"--match 4000: there are only (\d+) candidates \(--match 0…(\d+)\)", err)
    assert rc == 2 and said and int(said[2]) == int(said[1]) - 1 and len(err.strip().splitlines()) == 1
