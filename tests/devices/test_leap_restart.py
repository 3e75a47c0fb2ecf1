"""A Leap service restarting mid-recording: its timestamps start again lower, overlapping the
times already sent. ``animesh record`` keeps every frame, the recording plays across the
restart with every frame in order, and ``inspect`` says the device clock restarted."""
import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np

from animesh.devices.clip_source import RecordingSource
from animesh.devices.leap import LeapSource, load_playback
from animesh.devices.recording import read_recording, recording_to_clip
from support.devtools import collect
from support.leap_peer import PINCH, WAVE, LeapServer

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def restarted_session(back_s):
    """The real pinch recording, then the service restarts: the pinch and wave recordings again
    with timestamps that start ``back_s`` seconds before the last one already sent."""
    first = load_playback(PINCH)
    out = list(first)
    t = first[-1]["timestamp"] - int(back_s * 1e6)
    for part in (load_playback(PINCH), load_playback(WAVE)):  # the wave follows 16 ms after the pinch
        t0 = part[0]["timestamp"]
        out += [dict(f, id=100000 + len(out) + i, timestamp=t + f["timestamp"] - t0) for i, f in enumerate(part)]
        t = out[-1]["timestamp"] + 16_000
    return out, len(first)


def record_cli(port, out, expect, budget=60):
    """``animesh record --device leap`` until it reports ``expect`` frames (or a minute)."""
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from animesh.app.cli import main; sys.exit(main())",
                             "record", "--device", "leap", "--port", str(port), "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen, deadline = 0, time.monotonic() + 60
    while seen < expect and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        m = re.search(r"; (\d+) frames", line)
        seen = int(m.group(1)) if m else seen
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr
    return stdout


def test_record_keeps_every_frame_across_a_leap_service_restart(tmp_path):
    frames, n_first = restarted_session(back_s=1.5)  # overlapping: within the old run's times
    server = LeapServer(frames, fps=240).start()
    try:
        out = tmp_path / "leap.mcap"
        record_cli(server.port, out, len(frames))
    finally:
        server.stop()
    rec = read_recording(str(out))
    _, got = rec.streams["leap"]
    assert [f.t_device for f in got] == [f["timestamp"] * 1e-6 for f in frames]  # every frame, device time as sent
    arrival = np.array([f.t_engine for f in got])
    assert np.all(np.diff(arrival) > 0)  # arrival times rise through the restart

    # Replay plays every frame, in the order sent, on a rising timeline.
    src = RecordingSource(str(out), "leap", start=0.0)
    src.open()
    played = src.poll(1e9)
    assert len(played) == len(frames) and src.restarts == [n_first]
    t = np.array([f.t_device for f in played])
    assert np.all(np.diff(t) > 0)
    assert t[n_first - 1] == got[n_first - 1].t_device  # before the restart: the device's own times
    sk = src.topology.skeleton
    for f, raw in zip(played, frames):
        hand = raw["hands"][0]
        np.testing.assert_array_equal(f.positions[sk.index(f"{hand['type']}_palm")], hand["palmPosition"])
    clip = recording_to_clip(rec, "leap")
    assert clip.frame_count == len(frames) and np.all(np.diff(clip.times) > 0)

    # inspect says the device clock restarted, at the frame where it did.
    rc = subprocess.run([sys.executable, "-c", "import sys; from animesh.app.cli import main; sys.exit(main())",
                         "inspect", str(out), "--json"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert rc.returncode == 0, rc.stderr
    info = json.loads(rc.stdout)["routes"]["leap"]
    assert info["frames"] == len(frames) and info["restarts"] == 1
    assert info["restarted_at_frames"] == [n_first] and "restarted" in info["note"]


def test_live_leap_keeps_frames_when_the_clock_restarts_far_back():
    frames, n_first = restarted_session(back_s=12_000.0)  # the service counts from 0 again
    frames = frames[:n_first + 60]
    server = LeapServer(frames, fps=240).start()
    src = LeapSource(f"ws://127.0.0.1:{server.port}/v6.json")
    src.open()
    try:
        got = collect(src, len(frames), timeout=20.0)
    finally:
        src.close()
        server.stop()
    assert len(got) == len(frames) and src.restarts == 1 and src.status.faults == 0
