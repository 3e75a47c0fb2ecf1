"""Recorded frames on one rising timeline, across device clock restarts.

A device whose clock restarts mid-recording (a Leap service restarted, a bridge restarted)
makes ``t_device`` go back, or jump forward; the recording keeps every frame with its device
time untouched and its arrival (``t_engine``). :func:`play_times` is the timeline replay and
clips play on: device time within each run of the device clock, the arrival gap across a
restart.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from animesh.components.capture import Frame

RESTART_JUMP_S = 2.0  # a device clock jumping forward this much more than the arrivals did restarted


def play_times(frames: list[Frame]) -> tuple[np.ndarray, list[int]]:
    """One rising timeline for recorded frames across device clock restarts.

    Returns (times (F,) float64, restarts): within a run of the device clock a frame's time is
    its ``t_device`` plus the run's offset (0 for the first run, so a recording without a restart
    plays on its device times exactly); a frame whose ``t_device`` is not after the previous one,
    or jumps forward more than :data:`RESTART_JUMP_S` beyond the arrival gap, starts a new run,
    placed after the previous frame by the arrival gap (``t_engine``), or by the typical device
    step when arrivals do not rise. ``restarts`` lists the frames that start a run."""
    n = len(frames)
    dev = np.array([f.t_device for f in frames], dtype=np.float64)
    arr = np.array([f.t_engine for f in frames], dtype=np.float64)
    out = dev.copy()
    if n < 2:
        return out, []
    steps = np.diff(dev)
    good = steps[(steps > 0) & np.isfinite(steps)]
    typical = float(np.median(good)) if len(good) else 1.0 / 30.0
    offset, restarts = 0.0, []
    for i in range(1, n):
        step, gap = dev[i] - dev[i - 1], arr[i] - arr[i - 1]
        rising = np.isfinite(gap) and gap > 0
        if not step > 0 or (rising and step > gap + RESTART_JUMP_S):
            restarts.append(i)
            offset = out[i - 1] + (gap if rising else typical) - dev[i]
        out[i] = dev[i] + offset
        if not out[i] > out[i - 1]:  # rounding at a huge offset: keep the timeline rising
            out[i] = np.nextafter(out[i - 1], np.inf)
    return out, restarts


def on_play_timeline(frames: list[Frame]) -> tuple[list[Frame], list[int]]:
    """The frames with a finite device time, each with ``t_device`` moved onto the play
    timeline (:func:`play_times`; frames before the first restart keep theirs exactly), and
    the frames that start a new run of the device clock."""
    frames = [f for f in frames if np.isfinite(f.t_device)]
    times, restarts = play_times(frames)
    if restarts:
        frames = [dataclasses.replace(f, t_device=float(t)) for f, t in zip(frames, times)]
    return frames, restarts


def stream_summary(frames: list[Frame]) -> dict:
    """What ``inspect`` says of a recorded stream's times: frames, device time span, play span,
    and the device clock restarts (count, the frames that start a new run)."""
    if not frames:
        return {"frames": 0, "span": None, "restarts": 0}
    ok = [f for f in frames if np.isfinite(f.t_device)]
    times, restarts = play_times(ok)
    dev = [f.t_device for f in ok]
    out = {"frames": len(frames), "span": [min(dev), max(dev)] if dev else None,
           "play_seconds": float(times[-1] - times[0]) if len(times) else 0.0, "restarts": len(restarts)}
    if restarts:
        out["restarted_at_frames"] = restarts[:20]
        out["note"] = (f"the device clock restarted {len(restarts)} time(s) (device time went back or jumped); "
                       "every frame is kept and plays in order")
    return out


