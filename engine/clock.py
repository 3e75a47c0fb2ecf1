"""Fixed-timestep time and the drivers that advance it (DESIGN §2)."""
from __future__ import annotations

import time
from dataclasses import dataclass

DEFAULT_DT = 1.0 / 120.0
MAX_FRAME_DELTA = 0.25  # seconds of ticks one frame catches up; a longer frame's rest is dropped


@dataclass
class FixedClock:
    """Accumulator clock: ``advance(frame_delta)`` returns how many fixed steps to run (at most
    ``max_steps``, the frame delta clamped to ``max_delta``) and leaves ``alpha`` for render
    interpolation. ``time`` is the simulated time of the last fixed step.

    The defaults are the engine's one pacing policy (docs/DESIGN.md §8): a slow frame catches
    up all its ticks, up to a quarter second of them (30 at 120 Hz, cheap beside a frame); what
    a longer frame (a stall, a paused process) holds beyond that is dropped, not raced through,
    and counted in ``dropped_time`` (and by the Loop in telemetry, ``ticks_dropped``)."""

    dt: float = DEFAULT_DT
    max_delta: float = MAX_FRAME_DELTA
    max_steps: int | None = None  # None: as many as max_delta holds
    time: float = 0.0
    tick: int = 0
    accumulator: float = 0.0
    alpha: float = 0.0
    dropped_time: float = 0.0
    frame_end: float = 0.0  # the time this frame's fixed steps will reach (what ingest polls up to)

    def __post_init__(self) -> None:
        if self.max_steps is None:
            self.max_steps = max(int(round(self.max_delta / self.dt)), 1)

    def due(self, frame_delta: float) -> int:
        """The steps :meth:`advance` would run for ``frame_delta``, changing nothing."""
        d = min(max(frame_delta, 0.0), self.max_delta)
        return min(int((self.accumulator + d + 1e-6 * self.dt) // self.dt), self.max_steps)

    def advance(self, frame_delta: float) -> int:
        d = min(max(frame_delta, 0.0), self.max_delta)
        self.dropped_time += max(frame_delta, 0.0) - d
        self.accumulator += d
        # The tolerance keeps a whole step from being lost to rounding (7 × dt is 7 steps).
        steps = int((self.accumulator + 1e-6 * self.dt) // self.dt)
        taken = min(steps, self.max_steps)
        if steps > self.max_steps:
            self.dropped_time += (steps - self.max_steps) * self.dt
        self.accumulator = max(self.accumulator - steps * self.dt, 0.0)
        self.alpha = min(self.accumulator / self.dt, 1.0 - 1e-12)
        return taken

    def step(self) -> None:
        self.tick += 1
        self.time = self.tick * self.dt


class Loop:
    """Runs a Schedule on a World, one frame at a time: ``ingest`` once per frame, the ``fixed``
    stage once per fixed step (the first frame also runs tick 0, at time 0), then
    ``interpolate``, ``skin`` and ``render``. The World's ``clock`` resource is the FixedClock."""

    def __init__(self, world, schedule, clock: FixedClock | None = None) -> None:
        self.world = world
        self.schedule = schedule
        self.clock = clock or FixedClock()
        world.insert_resource("clock", self.clock)
        self._started = False
        self._ticked = False

    def startup(self) -> None:
        if not self._started:
            self.schedule.run_stage(self.world, "startup")
            self._started = True

    def frame(self, frame_delta: float, draw: bool = True, after_step=None) -> int:
        """Advance by ``frame_delta`` seconds; returns the fixed steps run. ``draw=False`` skips
        the skin and render stages (a headless run that wants no picture of this frame).
        ``after_step()`` runs after every fixed step (tick 0 included), between ticks, where a
        command may change the World; when it returns True the frame runs no further step (its
        time is dropped)."""
        self.startup()
        t0 = time.perf_counter()
        dropped = self.clock.dropped_time
        steps = self.clock.advance(frame_delta)
        self.clock.frame_end = (self.clock.tick + steps) * self.clock.dt
        self.schedule.run_stage(self.world, "ingest")
        first = 0
        stop = False
        if not self._ticked:
            self._ticked = True
            first = 1
            self.schedule.run_stage(self.world, "fixed")
            stop = after_step is not None and bool(after_step())
        ran = 0
        while ran < steps and not stop:
            self.clock.step()
            self.schedule.run_stage(self.world, "fixed")
            ran += 1
            stop = after_step is not None and bool(after_step())
        if ran < steps:
            self.clock.dropped_time += (steps - ran) * self.clock.dt
        steps = ran
        if self.clock.dropped_time > dropped:
            self.schedule.telemetry.count("ticks_dropped",
                                          int(round((self.clock.dropped_time - dropped) / self.clock.dt)))
        for stage in ("interpolate", "skin", "render") if draw else ("interpolate",):
            self.schedule.run_stage(self.world, stage)
        elapsed = time.perf_counter() - t0
        self.schedule.telemetry.record("frame", elapsed)
        # A frame of several ticks is held to the budget of as many ticks (DESIGN §6 budgets a tick).
        self.schedule.telemetry.record("tick", elapsed / max(steps + first, 1))
        return steps


class HeadlessDriver:
    """Simulated time: each frame advances by exactly ``frame_delta`` seconds, as fast as the CPU
    goes, until ``until(world)`` says stop or ``max_frames`` ran. Deterministic."""

    def __init__(self, loop: Loop, frame_delta: float | None = None) -> None:
        self.loop = loop
        self.frame_delta = frame_delta if frame_delta is not None else loop.clock.dt

    def run(self, seconds: float | None = None, max_frames: int = 10**9, until=None) -> int:
        frames = 0
        while frames < max_frames:
            if seconds is not None and self.loop.clock.time + 1e-12 >= seconds:
                break
            if until is not None and until(self.loop.world):
                break
            self.loop.frame(self.frame_delta)
            frames += 1
        return frames


class RealtimeDriver:
    """Wall clock (time.perf_counter) frames at up to ``fps``; ``stop()`` or ``seconds`` end it.
    ``runner`` is a Loop or anything with the same ``frame(frame_delta, draw=)`` and ``world``
    (an app Session, whose ``frame`` is the same policy with its own bookkeeping)."""

    def __init__(self, runner, fps: float = 60.0) -> None:
        self.runner = runner
        self.fps = fps
        self._stop = False

    def stop(self) -> None:
        self._stop = True

    def run(self, seconds: float | None = None, on_frame=None) -> int:
        frames = 0
        start = last = time.perf_counter()
        period = 1.0 / self.fps
        while not self._stop:
            now = time.perf_counter()
            if seconds is not None and now - start >= seconds:
                break
            self.runner.frame(now - last, draw=True)
            last = now
            frames += 1
            if on_frame is not None and on_frame(self.runner.world) is False:
                break
            spare = period - (time.perf_counter() - now)
            if spare > 0:
                time.sleep(spare)
        return frames
