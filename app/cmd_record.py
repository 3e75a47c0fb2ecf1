"""``animesh record --device ROUTE [--port N] [--listen HOST] [--units U] [--seconds S] --out FILE``.

Records the route's raw frames (before any filtering) into an MCAP recording
(``devices.recording``), one stream per source: the route itself, and for the Kinect bridges one
more per tracked person (``ROUTE@PERSON``). Prints frames, drops and faults about once a second;
status changes and faults are also written as events. Ends cleanly on Ctrl-C, after S seconds,
or when a recorded source ends. A Kinect bridge's units (given, or worked out from its first
frames) are written as an event of its stream, once known, so ``inspect`` can say them.
"""
from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import signal
import sys
import time

from animesh.app import argtypes
from animesh.devices.body_units import UNITS
from animesh.devices.recording import RecordingWriter
from animesh.devices.routes import check_route, make_route, with_units
from animesh.engine.errors import UserError


def add_arguments(p) -> None:
    p.add_argument("--device", required=True, type=argtypes.route(),
                   help="route: osceleton, kinectv2-osc, nimate, azure-kinect, leap, "
                                                    "serial:PATH, spacemouse, vmc, leap-playback:FILE, ...")
    p.add_argument("--port", type=argtypes.port(), default=None, help="port to listen on / connect to (route default)")
    p.add_argument("--listen", default="127.0.0.1", type=argtypes.host(),
                   help="address listeners bind (default 127.0.0.1)")
    p.add_argument("--units", choices=UNITS + ("auto",), default=None,
                   help="what a Kinect OSC bridge's numbers are (default: worked out from its first frames; "
                        "the same as ROUTE?units=U)")
    p.add_argument("--seconds",
                   type=argtypes.finite_float(0, argtypes.MAX_SECONDS, lo_open=True, wall_clock=True), default=None,
                   help="stop after this many seconds")
    p.add_argument("--out", required=True, type=argtypes.output_file(".mcap"), help="output .mcap file")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def stream_name(name: str) -> str:
    """A recording stream name for a source name (streams may not contain '/')."""
    return name.replace("/", "_") or "source"


class Recorder:
    """Polls a source (and its people) and writes every frame; usable without the CLI."""

    def __init__(self, source, writer, out=sys.stdout) -> None:
        self.source = source
        self.writer = writer
        self.out = out
        self.streams: dict[object, str] = {}
        self.frames = 0
        self._states: dict[str, tuple] = {}
        self._faults: dict[str, int] = {}
        self._units_said = ""

    def _sources(self):
        base = stream_name(self.source.name)
        yield base, self.source
        for pid, person in list(getattr(self.source, "people", {}).items()):
            yield f"{base}@{stream_name(str(pid))}", person

    def step(self, now: float) -> int:
        n = 0
        for stream, src in self._sources():
            frames = src.poll(now)
            st = src.status
            if frames and stream not in self._states:
                self.writer.add_stream(stream, src.topology)
                self._states[stream] = ()
            for f in frames:
                # A live frame that carries its arrival apart: the recording's t_engine is it.
                arrival = getattr(f, "t_arrival", None)
                live = arrival is not None and math.isfinite(arrival)
                self.writer.write_frame(stream, dataclasses.replace(f, t_engine=arrival) if live else f)
            n += len(frames)
            key = (st.state, st.reason)
            if stream in self._states and self._states[stream] != key:
                self._states[stream] = key
                self.writer.write_event(stream, {"event": "status", "state": st.state, "reason": st.reason,
                                                 "t_engine": now})
            if stream in self._states and st.faults != self._faults.get(stream, 0):
                self._faults[stream] = st.faults
                self.writer.write_event(stream, {"event": "fault", "faults": st.faults, "last": st.last_fault,
                                                 "dropped": st.dropped, "t_engine": now})
        self._say_units()
        self.frames += n
        return n

    def _say_units(self) -> None:
        """Write a bridge's units as an event of its stream once they are known (or change)."""
        info = getattr(self.source, "units_status", None)
        base = stream_name(self.source.name)
        if info is None or base not in self._states:
            return
        key = f"{info['units']}|{info['problem']}"
        if key != self._units_said:
            self._units_said = key
            self.writer.write_event(base, {"event": "units", **info})

    def line(self) -> str:
        st = self.source.status
        people = getattr(self.source, "people", {})
        extra = f", {len(people)} people" if people else ""
        info = getattr(self.source, "units_status", None)
        if info is not None:
            extra += f", units {info['units']}" + (f" ({info['problem']})" if info["problem"] else "")
        reason = f" ({st.reason})" if st.reason else ""
        return f"{self.source.name}: {st.state}{reason}; {self.frames} frames, {st.dropped} dropped, " \
               f"{st.faults} faults{extra}" + (f"; last fault: {st.last_fault}" if st.last_fault else "")


def run(args) -> int:
    try:
        spec = with_units(args.device, args.units)
    except (UserError, ValueError) as e:
        raise UserError(f"--units: {e}") from None
    source = make_route(spec, args.port, args.listen)
    stop = {"flag": False}

    def on_signal(signum, frame):
        stop["flag"] = True

    # What can never work is refused before the file is made: an address this machine cannot
    # listen on, a path that is not a serial port. (A device not there yet is waited for.)
    problem = source.port_problem() if hasattr(source, "port_problem") else None
    if problem is None and hasattr(source, "listen"):
        ok, why = check_route(spec, args.port, args.listen)
        problem = None if ok else why
    if problem:
        raise UserError(f"{args.device}: {problem}")
    source.open()
    old = signal.signal(signal.SIGINT, on_signal)
    old_term = signal.signal(signal.SIGTERM, on_signal)
    try:
        writer = RecordingWriter(args.out)
    except BaseException:
        source.close()
        signal.signal(signal.SIGINT, old)
        signal.signal(signal.SIGTERM, old_term)
        raise
    rec = Recorder(source, writer)
    port = getattr(source, "port", None)
    if not args.quiet:
        where = f" on {args.listen}:{port}" if port is not None and hasattr(source, "listen") else ""
        print(f"recording {args.device}{where} to {args.out}; Ctrl-C stops", flush=True)
    t_start = time.monotonic()
    t_print = t_start
    failed: OSError | None = None
    try:
        while not stop["flag"]:
            now = time.monotonic()
            rec.step(now)
            if args.seconds is not None and now - t_start >= args.seconds:
                break
            if source.status.reason in ("end of recording", "end of stream"):
                break
            if not args.quiet and now - t_print >= 1.0:
                t_print = now
                print(rec.line(), flush=True)
            time.sleep(0.005)
        rec.step(time.monotonic())
    except OSError as e:  # the disk filled, the file grew past a limit
        failed = e
    finally:
        final = rec.line()
        source.close()
        try:
            writer.close()
        except OSError as e:
            failed = failed or e
        signal.signal(signal.SIGINT, old)
        signal.signal(signal.SIGTERM, old_term)
    if failed is not None:
        # Frames already written stay readable (a recording cut off at any byte keeps what came
        # before); a file that holds none is removed rather than left as a partial file.
        if rec.frames == 0:
            with contextlib.suppress(OSError):
                os.unlink(args.out)
            raise UserError(f"cannot write {args.out}: {failed.strerror or failed}; nothing was recorded")
        raise UserError(f"cannot write {args.out}: {failed.strerror or failed}; the frames written "
                        "before it are kept and readable")
    if not args.quiet:
        print(final, flush=True)
        print(f"wrote {rec.frames} frames in {len(rec._states)} stream(s) to {args.out}", flush=True)
    return 0
