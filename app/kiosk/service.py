"""Keeping the kiosk running for months: the systemd unit, the run record and the stall
detector.

- :func:`unit_text` is what ``animesh kiosk --print-service`` writes: a unit that starts the
  kiosk after the graphical session (the display) is up and restarts it whenever it ends with a
  failure — a crash, a kill, or the stall detector's exit status 3. The exit chord ends it with
  status 0, which systemd leaves alone.
- :class:`RunRecord` keeps ``run.json`` in the state folder: when this run started, how the
  last one ended, how many restarts there were. A run that ends without writing its end (a
  kill, a crash, a power cut) is found out by the next one.
- :class:`StallDetector` is a thread that watches the frame loop's heartbeat; a loop that
  stopped for ``stall_seconds`` is written to the run record and the log, and the process
  exits with status 3 at once (``os._exit``: a stuck loop may hold locks a clean exit waits
  for), so the unit starts a fresh one.
"""
from __future__ import annotations

import datetime
import getpass
import logging
import os
import shlex
import sys
import threading
import time

from animesh.engine.fileio import read_json, write_json

log = logging.getLogger("animesh.kiosk")

STALL_EXIT = 3
RUN_RECORD = "run.json"


def _now_iso() -> str:
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


def unit_text(config_path: str, scope: str = "user", executable: str | None = None, display: str | None = None) -> str:
    """A systemd service unit for ``animesh kiosk --config CONFIG``. ``scope`` "user" (a
    ``systemctl --user`` unit of the account that is logged in on the display) or "system"
    (runs as the current user, after the display manager)."""
    exe = executable or os.path.join(os.path.dirname(os.path.abspath(sys.executable)), "animesh")
    cfg = os.path.abspath(config_path)
    cmd = " ".join(shlex.quote(p) for p in (exe, "kiosk", "--config", cfg))
    disp = display or os.environ.get("DISPLAY") or ":0"
    lines = ["[Unit]", "Description=animesh kiosk (" + os.path.basename(cfg) + ")"]
    if scope == "user":
        lines += ["After=graphical-session.target", "PartOf=graphical-session.target"]
    else:
        lines += ["After=graphical.target display-manager.service", "Wants=graphical.target"]
    lines += ["# restart for ever: never give up on a failing start", "StartLimitIntervalSec=0", "",
              "[Service]", "Type=simple", f"ExecStart={cmd}",
              f"WorkingDirectory={os.path.dirname(cfg)}",
              f"Environment=DISPLAY={disp}"]
    # The X server's cookie: the session's own where this is printed from one, else where a
    # bare X session (startx, a display manager without a desktop) keeps it.
    xauth = os.environ.get("XAUTHORITY")
    if scope == "system":
        lines += [f"User={getpass.getuser()}", f"Environment=XAUTHORITY={xauth or os.path.expanduser('~/.Xauthority')}"]
    else:
        lines += [f"Environment=XAUTHORITY={xauth or '%h/.Xauthority'}"]
    lines += ["# the exit keys end it with status 0; a crash, a kill or a stall (status 3) restarts it",
              "Restart=on-failure", "RestartSec=2", "TimeoutStopSec=10", "",
              # default.target: a bare X session has no graphical-session.target; before the
              # display is up the kiosk exits ("no screen") and is started again 2 s later.
              "[Install]", "WantedBy=" + ("default.target" if scope == "user" else "graphical.target"), ""]
    return "\n".join(lines)


class RunRecord:
    """``state_dir/run.json``: ``started``, ``pid``, ``restarts`` (runs that ended by failure, in
    all), ``last_restart`` ({"at", "why"}: when the kiosk last came back from a failure and what
    the failure was), ``ended`` (this run's end, once it ends: {"at", "why", "code"})."""

    def __init__(self, state_dir: str) -> None:
        self.path = os.path.join(state_dir, RUN_RECORD)
        prev = None
        if os.path.isfile(self.path):
            try:
                prev = read_json(self.path)
            except Exception as e:  # a broken record must not stop the show
                log.warning("run record %s unreadable (%s): starting a new one", self.path, e)
        prev = prev if isinstance(prev, dict) else None
        self.started = _now_iso()
        self.restarts = int(prev.get("restarts", 0)) if prev else 0
        self.last_restart = prev.get("last_restart") if prev else None
        ended = prev.get("ended") if prev else None
        if prev is not None and (ended is None or ended.get("code", 1) != 0):
            why = ended.get("why") if ended else "the process died without a word (killed, crashed or power lost)"
            self.restarts += 1
            self.last_restart = {"at": self.started, "why": why,
                                 "previous_start": prev.get("started")}
        self.ended = None
        self._lock = threading.Lock()
        self._write()

    def as_dict(self) -> dict:
        return {"started": self.started, "pid": os.getpid(), "restarts": self.restarts,
                "last_restart": self.last_restart, "ended": self.ended}

    def _write(self) -> None:
        try:
            write_json(self.path, self.as_dict())
        except OSError as e:
            log.warning("cannot write the run record %s: %s", self.path, e)

    def end(self, why: str, code: int) -> None:
        with self._lock:
            if self.ended is None:
                self.ended = {"at": _now_iso(), "why": why, "code": int(code)}
                self._write()


class StallDetector:
    """A daemon thread: when :meth:`beat` has not been called for ``seconds``, ``on_stall(gap)``
    runs (default: record it, log it, exit with STALL_EXIT). :meth:`start` arms it before the
    first frame; until the first ``first_beats`` beats (the first frames compile shaders and
    fill caches) the limit is ``first_seconds`` instead."""

    def __init__(self, seconds: float, record: RunRecord | None = None, on_stall=None, poll: float = 0.1,
                 first_seconds: float = 30.0, first_beats: int = 3) -> None:
        self.seconds = float(seconds)
        self.first_seconds = max(float(first_seconds), self.seconds)
        self.first_beats = int(first_beats)
        self.record = record
        self.on_stall = on_stall or self._exit
        self.poll = float(poll)
        self._last = time.monotonic()
        self._beats = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.fired = False

    def beat(self) -> None:
        self._last = time.monotonic()
        self._beats += 1

    def start(self) -> None:
        if self._thread is None:
            self._last = time.monotonic()
            self._beats = 0
            self._thread = threading.Thread(target=self._watch, name="animesh-kiosk-watchdog", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()

    def _watch(self) -> None:
        while not self._stop.wait(self.poll):
            gap = time.monotonic() - self._last
            if gap > (self.seconds if self._beats >= self.first_beats else self.first_seconds):
                self.fired = True
                self.on_stall(gap)
                return

    def _exit(self, gap: float) -> None:
        why = f"stall: the frame loop stopped for {gap:.1f} s"
        log.error("%s; exiting with status %d so the service restarts the kiosk", why, STALL_EXIT)
        if self.record is not None:
            self.record.end(why, STALL_EXIT)
        for h in logging.getLogger("animesh.kiosk").handlers:
            try:
                h.flush()
            except Exception:
                pass
        os._exit(STALL_EXIT)
