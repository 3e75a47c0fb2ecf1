"""engine.schedule (stages, after= ordering) and engine.clock (fixed step, clamps, drivers)."""
from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from animesh.engine.clock import DEFAULT_DT, FixedClock, HeadlessDriver, Loop
from animesh.engine.schedule import STAGES, Schedule
from animesh.engine.telemetry import Telemetry
from animesh.engine.world import World


def _recorder(log, name):
    def f(world):
        log.append(name)
    f.__name__ = name
    return f


# ------------------------------------------------------------------ schedule

# a ← b, a ← c, c ← d, b ← d (d after b and c): valid orders have a first and d last.
AFTER = {"a": (), "b": ("a",), "c": ("a",), "d": ("b", "c"), "e": ()}


@pytest.mark.parametrize("perm", list(itertools.permutations(AFTER))[::7])
def test_after_ordering_does_not_depend_on_registration_order(perm):
    log = []
    s = Schedule()
    for name in perm:
        s.add(_recorder(log, name), "fixed", after=AFTER[name])
    s.run_stage(World(), "fixed")
    assert sorted(log) == sorted(AFTER)
    for name, deps in AFTER.items():
        for d in deps:
            assert log.index(d) < log.index(name), (log, name, d)
    # One order whatever the registration order: compare with alphabetical registration.
    ref = Schedule()
    for name in sorted(AFTER):
        ref.add(_recorder([], name), "fixed", after=AFTER[name])
    assert [sp.name for sp in s.order("fixed")] == [sp.name for sp in ref.order("fixed")]


def test_cycle_is_an_error_naming_the_systems():
    s = Schedule()
    s.add(_recorder([], "x"), "fixed", after=("y",))
    s.add(_recorder([], "y"), "fixed", after=("z",))
    s.add(_recorder([], "z"), "fixed", after=("x",))
    s.add(_recorder([], "free"), "fixed")
    with pytest.raises(ValueError, match="cycle") as e:
        s.order("fixed")
    assert "x" in str(e.value) and "y" in str(e.value) and "z" in str(e.value)
    assert "free" not in str(e.value)


def test_unknown_system_unknown_stage_and_duplicates_are_errors():
    s = Schedule()
    s.add(_recorder([], "a"), "fixed", after=("nope",))
    with pytest.raises(ValueError, match="nope"):
        s.order("fixed")
    with pytest.raises(ValueError, match="stage"):
        Schedule().add(_recorder([], "a"), "physics")
    s2 = Schedule()
    s2.add(_recorder([], "a"), "fixed")
    with pytest.raises(ValueError, match="twice"):
        s2.add(_recorder([], "a"), "skin")


def test_after_a_system_of_a_later_stage_is_an_error_of_an_earlier_one_is_not():
    s = Schedule()
    s.add(_recorder([], "late"), "render")
    s.add(_recorder([], "early"), "ingest", after=("late",))
    with pytest.raises(ValueError, match="later stage"):
        s.order("ingest")
    ok = Schedule()
    ok.add(_recorder([], "first"), "ingest")
    ok.add(_recorder([], "second"), "skin", after=("first",))
    assert [sp.name for sp in ok.order("skin")] == ["second"]


def test_run_stage_records_telemetry_and_applies_commands():
    w = World()
    s = Schedule()

    def spawner(world):
        world.spawn(objects={"thing": 1})
    s.add(spawner, "fixed")
    s.run_stage(w, "fixed")
    assert len(w.alive) == 1  # applied between stages
    assert s.telemetry.series("spawner").shape == (1,)


def test_loop_runs_the_stages_in_order_with_n_fixed_steps():
    log = []
    s = Schedule()
    for stage in reversed(STAGES):  # registration order must not matter
        s.add(_recorder(log, stage), stage)
    clock = FixedClock(dt=0.01)
    loop = Loop(World(), s, clock)
    steps = loop.frame(0.035)
    assert steps == 3
    # The first frame also simulates tick 0 (time 0), before its three steps.
    assert log == ["startup", "ingest", "fixed", "fixed", "fixed", "fixed", "interpolate", "skin", "render"]
    log.clear()
    assert loop.frame(0.0) == 0
    assert log == ["ingest", "interpolate", "skin", "render"]  # startup and tick 0 ran once
    log.clear()
    loop.frame(0.01, draw=False)
    assert log == ["ingest", "fixed", "interpolate"]  # no picture of this frame: no skin, no render
    assert STAGES == ("startup", "ingest", "fixed", "interpolate", "skin", "render")


# ------------------------------------------------------------------ clock

def test_frame_delta_is_clamped_to_a_quarter_second_of_steps():
    c = FixedClock()
    assert c.dt == DEFAULT_DT == 1 / 120
    assert c.advance(10.0) == 30          # 10 s is clamped to 0.25 s = 30 steps
    assert 0.0 <= c.alpha < 1.0
    assert math.isclose(c.dropped_time, 10.0 - 30 * c.dt, rel_tol=1e-12)
    c8 = FixedClock(max_steps=8)
    assert c8.advance(10.0) == 8          # a cap on steps drops what the clamp kept
    assert math.isclose(c8.dropped_time, 10.0 - 8 * c8.dt, rel_tol=1e-12)
    c2 = FixedClock(dt=0.1)
    assert c2.advance(0.25) == 2          # clamp alone: 0.25 s at 0.1 s steps
    assert math.isclose(c2.alpha, 0.5, rel_tol=1e-9)
    assert c2.advance(-1.0) == 0          # time never runs backwards
    assert c2.dropped_time == 0.0


def test_alpha_is_the_fraction_of_a_step_left():
    c = FixedClock(dt=0.01)
    assert c.advance(0.025) == 2
    assert math.isclose(c.alpha, 0.5, rel_tol=1e-9)
    assert c.advance(0.005) == 1
    assert math.isclose(c.alpha, 0.0, abs_tol=1e-9)


def test_alpha_stays_below_one_and_whole_steps_are_not_lost_to_rounding():
    dt = 1 / 144
    c = FixedClock(dt=dt)
    assert c.advance(7 * dt) == 7
    c = FixedClock(dt=dt)
    for d in (0.048611111111111105, 0.006944444444444444, 0.013888888888888888, 0.27614992168860436):
        c.advance(d)
        assert 0.0 <= c.alpha < 1.0, c.alpha
        assert c.accumulator < dt


def test_step_counts_ticks_and_time():
    c = FixedClock()
    for _ in range(240):
        c.step()
    assert c.tick == 240 and c.time == 240 * c.dt


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-0.1, 2.0, allow_nan=False), min_size=1, max_size=40),
       st.sampled_from([1 / 120, 1 / 60, 0.01, 1 / 30, 0.0173]))
def test_accumulator_conserves_time(deltas, dt):
    """Every second given is either stepped, still in the accumulator, or counted as dropped."""
    c = FixedClock(dt=dt)
    total_steps = 0
    for d in deltas:
        n = c.advance(d)
        assert 0 <= n <= c.max_steps == max(round(0.25 / dt), 1)
        # Within rounding here; the exact bound alpha < 1 is test_alpha_stays_below_one_... below.
        assert 0.0 <= c.alpha < 1.0 + 1e-9
        assert 0.0 <= c.accumulator < dt * (1 + 1e-9)
        total_steps += n
    given_time = sum(max(d, 0.0) for d in deltas)
    assert math.isclose(total_steps * dt + c.accumulator + c.dropped_time, given_time, rel_tol=1e-9, abs_tol=1e-9)
    # Frames shorter than one step never lose time.
    if all(d < dt for d in deltas):
        assert c.dropped_time == 0.0


def test_headless_driver_is_deterministic_simulated_time():
    def run():
        log = []
        s = Schedule(telemetry=Telemetry())

        def fixed(world):
            log.append(world.resource("clock").time)
        s.add(fixed, "fixed")
        loop = Loop(World(), s, FixedClock())
        frames = HeadlessDriver(loop).run(seconds=1.0)
        return frames, log
    frames, log = run()
    assert frames == 120
    # Tick 0 at time 0, then one tick per frame up to 1 s.
    assert len(log) == 121 and log[0] == 0.0 and math.isclose(log[-1], 1.0, rel_tol=1e-12)
    assert run() == (frames, log)


# ------------------------------------------------------------------ telemetry and the realtime driver

def test_telemetry_percentiles_window_and_counters():
    tel = Telemetry(window=100)
    for i in range(1, 201):             # only the last 100 (101..200 ms) stay in the window
        tel.record("fk", i / 1000.0)
    tel.count("ticks", 3)
    tel.count("ticks")
    for s in (0.001, 0.003):
        tel.record_latency(s)
    s = tel.summary()
    fk = s["systems"]["fk"]
    assert fk["n"] == 100
    assert fk["max_ms"] == 200.0
    assert math.isclose(fk["p50_ms"], 150.5, rel_tol=1e-9)
    assert 198.0 < fk["p99_ms"] < 200.0
    assert s["counters"] == {"ticks": 4}
    assert math.isclose(s["latency"]["p50_ms"], 2.0, rel_tol=1e-9)
    assert Telemetry().summary()["latency"]["n"] == 0
    assert tel.series("fk").shape == (100,)


def test_realtime_driver_follows_the_wall_clock():
    import time as _time

    from animesh.engine.clock import RealtimeDriver
    s = Schedule()
    s.add(_recorder([], "tick"), "fixed")
    loop = Loop(World(), s, FixedClock(dt=0.01))
    t0 = _time.perf_counter()
    frames = RealtimeDriver(loop, fps=50).run(seconds=0.2)
    wall = _time.perf_counter() - t0
    # Up to 50 frames per second of the wall time it ran, never ahead of it (a busy machine may
    # give it fewer).
    assert 1 <= frames <= wall * 50 + 1
    # Simulated time is the wall time the frames covered: stepped, pending, or dropped by the clamp.
    c = loop.clock
    covered = c.tick * c.dt + c.accumulator + c.dropped_time
    assert 0.1 <= covered <= wall + 1e-9


def test_telemetry_reports_every_measurement_over_its_budget():
    tel = Telemetry(budgets={"frame": 0.002})
    times = [0.001] * 10 + [0.005] + [0.001] * 5 + [0.0021, 0.009] + [0.001] * 20
    for s in times:
        tel.record("frame", s)
    tel.record("fk", 1.0)  # no budget: never reported
    over = tel.summary()["over_budget"]
    assert set(over) == {"frame"}
    f = over["frame"]
    assert f["count"] == 3 and f["of"] == len(times) and f["budget_ms"] == 2.0
    assert f["worst_ms"] == 9.0
    assert f["recent"] == [[10, 5.0], [16, 2.1], [17, 9.0]]
    # The default budget is DESIGN's full-tick 2 ms, with none over on a quiet start.
    assert Telemetry().summary()["over_budget"] == {"tick": {"budget_ms": 2.0, "count": 0, "of": 0,
                                                             "worst_ms": None, "recent": []}}
