"""Leap Motion: the WebSocket JSON protocol (v6) and leapjs-playback recordings.

Live: :class:`LeapSource` connects to ``ws://127.0.0.1:6437/v6.json`` (the Leap service's
WebSocket), asks for frames in the background, and decodes each frame message: ``timestamp``
in device microseconds, ``hands`` (``id``, ``type`` left/right, ``palmPosition``,
``confidence``) and ``pointables`` (``handId``, ``type`` 0 thumb … 4 pinky, ``mcpPosition``,
``pipPosition``, ``dipPosition``, ``tipPosition``). The service's first message is
``{"serviceVersion": ..., "version": 6}``; other messages without a ``timestamp`` (device
events) are ignored. The connection is retried every ``retry_s`` while it is down. Timestamps
that start again lower (the service restarted, with or without dropping the connection) begin
a new run of the device clock: every frame is kept (``restarts`` counts them); recordings and
replay handle the device time going back (``devices.recording.play_times``).

Recorded: :class:`LeapPlaybackSource` plays a leapjs-playback JSON recording (``{"metadata":
{..., "protocolVersion": 6}, "frames": [frame, ...]}``, frames as the service sends them) on
the engine clock, or hands back all frames at once (:meth:`LeapPlaybackSource.frames`).

Topology: ``devices.joint_sets.LEAP_HANDS`` (42 joints: per hand a palm and four points per
finger), positions in millimetres (units 0.001), Leap axes (right-handed, +Y up from the
device, +Z toward the user). A hand not in view is absent: confidence 0 and NaN positions. The
natural view (``Topology.view``) looks down at the hand from above, fingers up the screen, as the
performer sees it.
"""
from __future__ import annotations

import asyncio
import json
import threading
import time

import numpy as np

from animesh.components.capture import Frame, mark_absent
from animesh.components.motion import Clip
from animesh.devices import joint_sets
from animesh.devices.live import LiveSource
from animesh.devices.source import CONNECTING, LIVE, LOST, SourceStatus, Topology
from animesh.engine.errors import FormatError
from animesh.engine.fileio import read_json

DEFAULT_URL = "ws://127.0.0.1:6437/v6.json"
_SKELETON = joint_sets.skeleton(joint_sets.LEAP_HANDS)
_INDEX = {n: i for i, n in enumerate(_SKELETON.names)}


NATURAL_VIEW = joint_sets.LEAP_VIEW


def leap_topology() -> Topology:
    return Topology(_SKELETON, units=0.001, up=np.array([0.0, 1.0, 0.0]),
                    forward=np.array([0.0, 0.0, -1.0]), kind="positions", view=NATURAL_VIEW)


def decode_frame(msg: dict) -> tuple[float, np.ndarray, np.ndarray]:
    """A v6 frame message → (t_device seconds, positions (42, 3) float64 mm, confidence (42,) float32);
    the joints of a hand not in the frame are NaN with confidence 0.

    Raises ValueError (or KeyError/TypeError) for a frame that does not follow the protocol."""
    t = float(msg["timestamp"]) * 1e-6
    pos = np.zeros((_SKELETON.joint_count, 3))
    conf = np.zeros(_SKELETON.joint_count, dtype=np.float32)
    sides: dict[object, str] = {}
    for hand in msg.get("hands") or ():
        if not isinstance(hand, dict):
            raise ValueError(f"a hand is {type(hand).__name__}, not an object")
        side = str(hand["type"]).lower()
        if side not in ("left", "right") or side in sides.values():
            continue
        sides[hand["id"]] = side
        c = np.float32(hand.get("confidence", 1.0))
        i = _INDEX[f"{side}_palm"]
        pos[i] = [float(v) for v in hand["palmPosition"]]
        conf[i] = c
    for p in msg.get("pointables") or ():
        if not isinstance(p, dict):
            raise ValueError(f"a pointable is {type(p).__name__}, not an object")
        side = sides.get(p.get("handId"))
        finger = p.get("type")
        if side is None or p.get("tool") or not isinstance(finger, int) or not 0 <= finger < 5:
            continue
        name = joint_sets.LEAP_FINGERS[finger]
        for point in joint_sets.LEAP_POINTS:
            value = p.get(f"{point}Position")
            if value is None:
                continue
            i = _INDEX[f"{side}_{name}_{point}"]
            pos[i] = [float(v) for v in value]
            conf[i] = conf[_INDEX[f"{side}_palm"]]
    return t, mark_absent(pos, conf), conf


class LeapSource(LiveSource):
    """Live Leap Motion frames over WebSocket; reconnects by itself."""

    def __init__(self, url: str = DEFAULT_URL, retry_s: float = 0.5, capacity: int = 1024) -> None:
        super().__init__("leap", leap_topology(), capacity)
        self.url = url
        self.retry_s = float(retry_s)
        self.service_version: object = None
        self.connects = 0
        self.restarts = 0  # times the device clock started again lower (a service restart)
        self._last_device: float | None = None
        self._stop_flag = threading.Event()
        self._thread: threading.Thread | None = None

    def _start(self) -> None:
        self._stop_flag.clear()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main()), name="leap ws", daemon=True)
        self._thread.start()

    def _stop(self) -> None:
        self._stop_flag.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None

    def handle_message(self, text, arrival: float) -> None:
        """One WebSocket message (public for tests and benchmarks)."""
        try:
            msg = json.loads(text)
        except (ValueError, TypeError) as err:
            self.fault(f"message is not JSON: {err}")
            return
        if not isinstance(msg, dict):
            self.fault("message is not a JSON object")
            return
        if "timestamp" not in msg:
            if "version" in msg:
                self.service_version = msg.get("serviceVersion", msg["version"])
            return  # device and focus events carry no frame
        try:
            t, pos, conf = decode_frame(msg)
        except (ValueError, KeyError, TypeError) as err:
            self.fault(f"frame {msg.get('id')}: {err!r}")
            return
        if self._last_device is not None and t < self._last_device:
            # The service restarted (its timestamps count from its own start) or the device was
            # replugged: a new run of the device clock, not frames from the past. Map it afresh
            # so every frame of the new run is kept, even where its times overlap the old run's.
            self.restarts += 1
            with self._lock:
                self.clock.reset()
        self._last_device = t
        self.emit(t, arrival, positions=pos, confidence=conf)

    async def _main(self) -> None:
        try:
            from websockets.asyncio.client import connect
        except ImportError:  # websockets < 13
            from websockets import connect  # type: ignore[no-redef]
        first = True
        while not self._stop_flag.is_set():
            try:
                async with connect(self.url, open_timeout=2.0, ping_interval=None, max_size=1 << 22,
                                   compression=None) as ws:
                    self.connects += 1
                    with self._lock:
                        self.clock.reset()
                    self._last_device = None
                    for request in ({"background": True}, {"focused": True}, {"enableGestures": False}):
                        await ws.send(json.dumps(request))
                    self.link(True)
                    while not self._stop_flag.is_set():
                        try:
                            text = await asyncio.wait_for(ws.recv(), 0.2)
                        except asyncio.TimeoutError:
                            continue
                        self.handle_message(text, time.monotonic())
            except Exception as err:
                if self._stop_flag.is_set():
                    break
                reason = f"{self.url}: {type(err).__name__}: {err}".rstrip(": ")
                self.link(False, CONNECTING if first else LOST, reason)
                first = first and self.connects == 0
                await asyncio.sleep(self.retry_s)
                continue
            if not self._stop_flag.is_set():
                self.link(False, LOST, "the Leap service closed the connection")
                first = False
                await asyncio.sleep(self.retry_s)


def load_playback(path: str) -> list[dict]:
    """The frames of a leapjs-playback JSON recording; FormatError if it is not one."""
    doc = read_json(path, ".lz recordings must be decompressed first")
    if not isinstance(doc, dict) or not isinstance(doc.get("frames"), list):
        raise FormatError(f"{path}: no 'frames' list: not a leapjs-playback recording")
    meta = doc.get("metadata") or {}
    if meta.get("protocolVersion", 6) != 6:
        raise FormatError(f"{path}: protocol version {meta.get('protocolVersion')}, only 6 is supported")
    frames = [f for f in doc["frames"] if isinstance(f, dict) and "timestamp" in f]
    if not frames:
        packed = any(isinstance(f, list) for f in doc["frames"])
        raise FormatError(f"{path}: " + ("packed frames (format 0.2) are not supported" if packed else "no frames"))
    return frames


class LeapPlaybackSource:
    """A leapjs-playback recording played on the engine clock (speed 1 = real time).

    ``poll(now)`` returns the frames due since ``open`` (the first poll is time 0); with
    ``loop`` it starts again at the end (device time keeps increasing). Without loop, the status
    becomes lost, reason "end of recording", once every frame was delivered."""

    def __init__(self, path: str, loop: bool = False, speed: float = 1.0) -> None:
        self.name = f"leap-playback:{path}"
        self.path = path
        self.loop = loop
        self.speed = float(speed)
        self.topology = leap_topology()
        self.status = SourceStatus(CONNECTING, "not opened")
        self._decoded: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._t0: float | None = None
        self._next = 0
        self._lap = 0

    def open(self) -> None:
        self._decoded = []
        for i, msg in enumerate(load_playback(self.path)):
            try:
                self._decoded.append(decode_frame(msg))
            except (ValueError, KeyError, TypeError) as err:
                self.status.faults += 1
                self.status.last_fault = f"frame {i}: {err!r}"
        self._t0, self._next, self._lap = None, 0, 0
        self.status.state, self.status.reason = CONNECTING, "waiting for the first poll"

    def close(self) -> None:
        self.status.state, self.status.reason = LOST, "closed"

    @property
    def span(self) -> float:
        """Seconds from the first to the last frame (device clock)."""
        return self._decoded[-1][0] - self._decoded[0][0] if self._decoded else 0.0

    def frames(self) -> list[Frame]:
        """Every frame, t_engine = seconds since the first frame (none when no frame decodes)."""
        if not self._decoded:
            self.open()
        if not self._decoded:
            return []
        t_first = self._decoded[0][0]
        return [Frame(t_device=t, t_engine=t - t_first, positions=p, confidence=c) for t, p, c in self._decoded]

    def poll(self, now: float | None = None) -> list[Frame]:
        now = time.monotonic() if now is None else now
        if not self._decoded or self.status.reason == "closed":
            return []
        if self._t0 is None:
            self._t0 = now
        t_first = self._decoded[0][0]
        lap_len = self.span + (self.span / max(len(self._decoded) - 1, 1))
        out = []
        while True:
            if self._next >= len(self._decoded):
                if not self.loop:
                    break
                self._next, self._lap = 0, self._lap + 1
            t, p, c = self._decoded[self._next]
            rel = (t - t_first) + self._lap * lap_len
            if rel / self.speed > now - self._t0:
                break
            out.append(Frame(t_device=t_first + rel, t_engine=self._t0 + rel / self.speed,
                             positions=p.copy(), confidence=c.copy()))
            self._next += 1
        self.status.frames += len(out)
        if self._next >= len(self._decoded) and not self.loop:
            self.status.state, self.status.reason = LOST, "end of recording"
        else:
            self.status.state, self.status.reason = LIVE, ""
        return out


def leap_playback_clip(path: str) -> Clip:
    """A leapjs-playback recording as a positions Clip (millimetres → the topology's units are
    kept as the file has them; times from 0). Frames that fail to decode are left out and
    counted in ``clip.warnings``."""
    src = LeapPlaybackSource(path)
    frames = src.frames()
    if not frames:
        raise FormatError(f"{path}: no frame could be decoded ({src.status.last_fault or 'none given'})")
    sk = src.topology.skeleton
    times = np.array([f.t_engine for f in frames])
    keep = np.concatenate([[True], np.diff(times) > 0])  # a clip's times rise strictly
    frames = [f for f, k in zip(frames, keep) if k]
    pos = np.stack([f.positions for f in frames])
    conf = np.stack([f.confidence for f in frames]) if frames[0].confidence is not None else None
    # Joints not seen (an absent hand) are absent: NaN with confidence 0.
    pos = mark_absent(pos, conf)
    f, j = pos.shape[:2]
    ident = np.zeros((f, j, 4))
    ident[..., 3] = 1.0
    clip = Clip(sk, times[keep], ident, np.broadcast_to(sk.offset, (f, j, 3)).copy(), name=path,
                world_positions=pos, meta={"forward": src.topology.forward.copy(), "units": src.topology.units,
                                           "kind": "positions", "confidence": conf, "view": NATURAL_VIEW})
    if src.status.faults:
        clip.warnings.append(f"{src.status.faults} frames could not be decoded ({src.status.last_fault})")
    return clip

