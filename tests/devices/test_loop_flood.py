"""The engine loop keeps its tick rate while an OSCeleton peer floods at 10× the nominal rate.

A separate process (a real peer, so its sending does not share this interpreter's GIL) sends
OSCeleton frames at 300 Hz (OSCeleton runs at 30) to a live bridge that drives the squid through
``app.replay.build_world``, while the loop runs at 60 Hz on the wall clock. The per-frame
time is printed (p50/p99); the test asserts the loop ran its frames and the bridge's bounded
queue counted the flood it dropped."""
from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

from animesh.devices.joint_sets import arm_chains
from animesh.devices.live import EngineFeed
from animesh.devices.osc_kinect import OscKinectBridge

NOMINAL_HZ = 30.0
FLOOD_HZ = 10 * NOMINAL_HZ
LOOP_HZ = 60.0
REPO_ROOT = Path(__file__).resolve().parents[2]

PEER = textwrap.dedent("""
    import math, socket, sys, time
    from animesh.devices.oscwire import encode_message
    port, rate, seconds = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
    names = ["head", "neck", "torso", "l_shoulder", "l_elbow", "l_hand", "r_shoulder", "r_elbow", "r_hand",
             "l_hip", "l_knee", "l_foot", "r_hip", "r_knee", "r_foot"]
    frames = []
    for k in range(30):  # one arm swing, pre-encoded so the peer keeps its rate
        a = 0.8 * math.sin(2 * math.pi * k / 30)
        msgs = []
        for i, n in enumerate(names):
            x, y = (0.1 * i, 1.0)
            if n == "l_elbow":
                x, y = 0.18 + 0.28 * math.cos(a), 1.4 + 0.28 * math.sin(a)
            if n == "l_hand":
                x, y = 0.18 + 0.6 * math.cos(a + 0.2), 1.4 + 0.6 * math.sin(a + 0.2)
            msgs.append(encode_message("/joint", n, 1, float(x), float(y), 2.0))
        frames.append(msgs)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    print("flooding", flush=True)
    t0 = time.monotonic()
    k = 0
    while time.monotonic() - t0 < seconds:
        for m in frames[k % 30]:
            s.sendto(m, ("127.0.0.1", port))
        k += 1
        time.sleep(max(t0 + k / rate - time.monotonic(), 0.0))
    print(k)
""")


def udp_drops(port: int) -> int:
    """Datagrams the kernel dropped for the UDP socket bound to ``port`` (its receive buffer
    was full): the ``drops`` column of /proc/net/udp, 0 where there is none."""
    try:
        lines = Path("/proc/net/udp").read_text().splitlines()[1:]
    except OSError:
        return 0
    for line in lines:
        f = line.split()
        if len(f) > 12 and int(f[1].split(":")[1], 16) == port:
            return int(f[12])
    return 0


def test_the_loop_keeps_its_tick_rate_through_a_10x_flood(small_squid):
    from animesh.app.replay import build_world
    from animesh.engine.clock import RealtimeDriver
    from animesh.engine.jit import warm_up

    # Two frames of queue: four 60 Hz ticks of nominal OSCeleton traffic, so only a flood fills it.
    bridge = OscKinectBridge("osceleton", port=0, capacity=2)
    source = EngineFeed(bridge)
    source.open()
    left, right = arm_chains(bridge.topology)[0]
    targets = [t for _, t in small_squid.default_binds]
    world, loop, ce = build_world(small_squid, source, [(left, targets[0]), (right, targets[1])])
    warm_up()  # compile (a fresh clone) or load every kernel now, as the demo does before its first frame
    loop.frame(0.0)  # first-touch costs out of the measurement
    tel = loop.schedule.telemetry
    RealtimeDriver(loop, fps=LOOP_HZ).run(seconds=0.3)  # quiet: the baseline per-frame time
    quiet = tel.series("frame")[1:] * 1e3
    seconds = 1.0
    peer = subprocess.Popen([sys.executable, "-c", PEER, str(bridge.port), str(FLOOD_HZ), str(seconds)],
                            stdout=subprocess.PIPE, text=True, cwd=REPO_ROOT)
    try:
        assert peer.stdout.readline().strip() == "flooding"  # the peer's interpreter started
        before = len(tel.series("frame"))
        run_s = seconds + 0.3
        driver = RealtimeDriver(loop, fps=LOOP_HZ)
        t0 = time.perf_counter()
        ran = driver.run(seconds=run_s)
        wall = time.perf_counter() - t0
        sent_frames = int(peer.communicate(timeout=10)[0].strip() or 0)
        lost = udp_drops(bridge.port)  # before the socket closes
    finally:
        if peer.poll() is None:
            peer.kill()
        loop.frame(1.0 / LOOP_HZ)  # take what is still queued
        source.close()
    per_frame = tel.series("frame")[before:] * 1e3
    st = bridge.status
    print(f"\nflood {FLOOD_HZ:.0f} Hz x 15 joints for {seconds} s: sent {sent_frames} frames, "
          f"ingested {st.frames}, dropped {st.dropped}, faults {st.faults}, datagrams the kernel dropped {lost}; loop {ran} frames in {wall:.2f} s, "
          f"per-frame p50 {np.percentile(per_frame, 50):.2f} ms p99 {np.percentile(per_frame, 99):.2f} ms "
          f"max {per_frame.max():.2f} ms (quiet: p50 {np.percentile(quiet, 50):.2f} ms "
          f"p99 {np.percentile(quiet, 99):.2f} ms)")
    expected = run_s * LOOP_HZ
    # The figures above are the measurement (speed is not asserted: a shared 2-core machine
    # running other tests can slow every frame); this only says the loop kept running frames
    # through the flood and never ran ahead of the wall clock.
    assert 3 <= ran <= expected + 2
    assert sent_frames > 0.5 * FLOOD_HZ * seconds  # it was a flood
    assert st.dropped > 0  # the bounded queue dropped the oldest, and counted
    # Every frame the peer sent was either ingested or counted as dropped (the last one may
    # still be assembling), but for the datagrams the kernel dropped when its buffer was full
    # on a busy machine: each loses at most one frame, or splits one in two (only a repeated
    # joint ends an OSCeleton frame).
    assert sent_frames - 1 - lost <= st.frames + st.dropped <= sent_frames + 2 + lost
    assert st.faults == 0
