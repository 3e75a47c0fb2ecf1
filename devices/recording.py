"""The engine's recording format: timestamped multi-stream logs in MCAP (https://mcap.dev).

A recording holds one or more streams ("routes"). Stream ``<name>`` has three MCAP channels:

``/<name>/topology`` — message encoding ``json``: one message, written first, an object
    ``{"format": "animesh.topology/1", "source": name, "kind": "rotations" | "positions",
    "joints": [J names], "parents": [J ints], "offsets": [[x, y, z] × J],
    "rest_rotations": [[x, y, z, w] × J], "units": metres per unit, "up": [3],
    "forward": [3], "handedness": "right" | "left"}``;
``/<name>/frames`` — message encoding ``animesh.frame/1``, one message per Frame, log_time and
    publish_time = the frame's device timestamp in integer nanoseconds (clamped at 0), the
    exact float in the payload. Payload, little-endian::

        offset  size  field
        0       4     magic b"AMF1"
        4       4     uint32  J (joint count)
        8       8     float64 t_device (seconds)
        16      8     float64 t_engine (seconds)
        24      8     int64   tick
        32      1     uint8   flags: 1 positions, 2 rotations, 4 translations, 8 confidence
        33      3     zero padding
        36      …     the present arrays in this order, C order: positions (J, 3) float64,
                      rotations (J, 4) float64 (x, y, z, w), translations (J, 3) float64,
                      confidence (J,) float32

``/<name>/faults`` — message encoding ``json``: fault and status events, free-form objects
    (``{"event": "units", "units": "mm", "how": ..., "problem": ...}`` says what a Kinect
    bridge's numbers were).

Times: ``t_device`` is the device's own timestamp, untouched; ``t_engine`` the frame's arrival
on the recording machine's monotonic clock. A device whose clock restarts (a Leap service
restarted mid-recording) makes ``t_device`` go back, or jump; every frame is kept, and
:func:`devices.timeline.play_times` lays the frames on one rising timeline: device time within each run of the
device clock, the arrival gap across a restart. Replay and :func:`recording_to_clip` play on it.

Crash safety: messages are written unchunked, each as a complete MCAP record, and the file is
flushed to the operating system whenever a second of device time (or of wall time) has passed
since the last flush, and after every topology and event. A writer killed with SIGKILL therefore
leaves a valid MCAP prefix holding at least everything up to the last second; :func:`read_recording`
reads records in order without needing the summary or footer and drops a torn last record (or
chunk, for chunked files from other writers) with a warning.
"""
from __future__ import annotations

import json
import os
import struct
import time
from dataclasses import dataclass, field

import lz4.frame
import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Footer, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from animesh.components.capture import Frame, mark_absent
from animesh.components.motion import Clip
from animesh.components.skeleton import Skeleton
from animesh.devices.joint_sets import natural_view
from animesh.devices.source import Topology, implausible
from animesh.devices.timeline import play_times
from animesh.engine.errors import FormatError, UserError
from animesh.engine.limits import MAX_JOINTS

FRAME_ENCODING = "animesh.frame/1"
TOPOLOGY_FORMAT = "animesh.topology/1"
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_FRAME_MAGIC = b"AMF1"
_HEAD = struct.Struct("<4sIddqB3x")
_POS, _ROT, _TRA, _CONF = 1, 2, 4, 8
_JSON_SCHEMA = json.dumps({"type": "object"}).encode()


# ------------------------------------------------------------------ message encodings

def topology_to_json(name: str, topology: Topology) -> dict:
    sk = topology.skeleton
    return {
        "format": TOPOLOGY_FORMAT, "source": name, "kind": topology.kind,
        "joints": list(sk.names), "parents": [int(p) for p in sk.parent],
        "offsets": sk.offset.tolist(), "rest_rotations": sk.rest_rotation.tolist(),
        "units": float(topology.units), "up": np.asarray(topology.up, dtype=float).tolist(),
        "forward": np.asarray(topology.forward, dtype=float).tolist(),
        "handedness": topology.handedness,
        **({"view": [list(map(float, topology.view[0])), list(map(float, topology.view[1]))]}
           if topology.view is not None else {}),
    }


def topology_from_json(obj: dict) -> Topology:
    """Inverse of :func:`topology_to_json`; raises ValueError/KeyError/TypeError on bad input."""
    if obj.get("format") != TOPOLOGY_FORMAT:
        raise ValueError(f"unknown topology format {str(obj.get('format'))[:40]!r}")
    joints, parents = obj["joints"], obj["parents"]
    if not isinstance(joints, list) or len(joints) > MAX_JOINTS:
        raise ValueError(f"a topology of more than {MAX_JOINTS} joints, the limit of a skeleton")
    if not isinstance(parents, list) or not all(isinstance(k, int) and -1 <= k < len(joints) for k in parents):
        raise ValueError("parents must be joint indices from -1 to the joint count")
    sk = Skeleton(obj["joints"], obj["parents"], obj["offsets"], obj.get("rest_rotations"))
    if not (np.all(np.isfinite(sk.offset)) and np.all(np.isfinite(sk.rest_rotation))):
        raise ValueError("offsets and rest_rotations must be finite numbers")
    kind = obj.get("kind", "rotations")
    if kind not in ("rotations", "positions"):
        raise ValueError(f"unknown stream kind {kind!r}")
    units = float(obj.get("units", 1.0))
    if not (np.isfinite(units) and units > 0):
        raise ValueError(f"units {units!r}: expected a positive number of metres per unit")
    axes = {}
    for key, default in (("up", (0, 1, 0)), ("forward", (0, 0, -1))):
        v = np.asarray(obj.get(key, default), dtype=np.float64).reshape(3)
        if not (np.all(np.isfinite(v)) and np.linalg.norm(v) > 1e-9):
            raise ValueError(f"{key} must be a non-zero direction of 3 finite numbers")
        axes[key] = v
    return Topology(skeleton=sk, units=units, up=axes["up"], forward=axes["forward"],
                    kind=kind, handedness=str(obj.get("handedness", "right")),
                    view=_view(obj["view"]) if "view" in obj else natural_view(sk))


def _view(v):
    """A topology's natural view ((3,), (3,)) from JSON, or None."""
    if v is None:
        return None
    d, u = (np.asarray(x, dtype=np.float64).reshape(3) for x in v)
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(u))):
        raise ValueError("view must be finite numbers")
    return tuple(d.tolist()), tuple(u.tolist())


def encode_frame(frame: Frame, joint_count: int) -> bytes:
    """One Frame as an ``animesh.frame/1`` payload (layout in the module docstring)."""
    j = int(joint_count)
    parts, flags = [], 0
    for bit, arr, width, dt in ((_POS, frame.positions, 3, "<f8"), (_ROT, frame.rotations, 4, "<f8"),
                                (_TRA, frame.translations, 3, "<f8"), (_CONF, frame.confidence, 1, "<f4")):
        if arr is None:
            continue
        a = np.ascontiguousarray(arr, dtype=dt)
        if a.size != j * width:
            raise ValueError(f"frame array of shape {np.shape(arr)} does not fit {j} joints")
        parts.append(a.tobytes())
        flags |= bit
    head = _HEAD.pack(_FRAME_MAGIC, j, float(frame.t_device), float(frame.t_engine), int(frame.tick), flags)
    return head + b"".join(parts)


def decode_frame(data: bytes) -> Frame:
    """Inverse of :func:`encode_frame`; raises ValueError on a malformed payload."""
    if len(data) < _HEAD.size:
        raise ValueError(f"frame message of {len(data)} bytes is shorter than its header")
    magic, j, t_dev, t_eng, tick, flags = _HEAD.unpack_from(data, 0)
    if magic != _FRAME_MAGIC:
        raise ValueError(f"frame message starts with {magic!r}, not {_FRAME_MAGIC!r}")
    if flags & ~0xF:
        raise ValueError(f"frame message has unknown flags {flags:#x}")
    layout = [(b, w, dt, sz) for b, w, dt, sz in ((_POS, 3, "<f8", 8), (_ROT, 4, "<f8", 8),
                                                    (_TRA, 3, "<f8", 8), (_CONF, 1, "<f4", 4)) if flags & b]
    need = _HEAD.size + sum(j * w * sz for _, w, _, sz in layout)
    if len(data) != need:
        raise ValueError(f"frame message has {len(data)} bytes, its header says {need}")
    out = {}
    off = _HEAD.size
    for bit, w, dt, sz in layout:
        a = np.frombuffer(data, dtype=dt, count=j * w, offset=off).copy()
        out[bit] = a.reshape(j, w) if w > 1 else a
        off += j * w * sz
    conf = out.get(_CONF)
    return Frame(t_device=t_dev, t_engine=t_eng, tick=tick,
                 positions=None if _POS not in out else out[_POS].astype(np.float64),
                 rotations=out.get(_ROT), translations=out.get(_TRA),
                 confidence=None if conf is None else conf.astype(np.float32))


def _ns(t: float) -> int:
    return max(0, int(round(float(t) * 1e9))) if np.isfinite(t) else 0


# ------------------------------------------------------------------------------ writer

class RecordingWriter:
    """Append-only MCAP writer for one or more streams.

    ``flush_interval`` seconds of device time (or wall time, by ``clock``) between flushes to
    the operating system; a killed process keeps everything written before the last flush."""

    def __init__(self, path, *, flush_interval: float = 1.0, clock=time.monotonic) -> None:
        self.path = os.fspath(path)
        try:
            self._fh = open(self.path, "wb")
        except OSError as e:
            raise UserError(f"{self.path}: cannot write: {e.strerror or e}") from None
        self._mcap = McapWriter(self._fh, use_chunking=False, compression=CompressionType.NONE)
        self._mcap.start(profile="animesh", library="animesh recording 1")
        self._json_schema = self._mcap.register_schema("animesh.json", "jsonschema", _JSON_SCHEMA)
        self._streams: dict[str, dict] = {}
        self._interval = float(flush_interval)
        self._clock = clock
        self._last_flush_wall = clock()
        self._last_flush_dev: float | None = None
        self._last_t = 0.0
        self._closed = False
        self.flush()

    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def add_stream(self, name: str, topology: Topology) -> None:
        """Declare stream ``name``; its topology is written (and flushed) at once."""
        if self._closed:
            raise ValueError("recording is closed")
        if name in self._streams:
            raise ValueError(f"stream {name!r} already added")
        if not name or "/" in name:
            raise ValueError(f"stream name {name!r} must be non-empty and without '/'")
        ids = {
            "topology": self._mcap.register_channel(f"/{name}/topology", "json", self._json_schema),
            "frames": self._mcap.register_channel(f"/{name}/frames", FRAME_ENCODING, 0),
            "faults": self._mcap.register_channel(f"/{name}/faults", "json", self._json_schema),
        }
        self._streams[name] = {"ids": ids, "joints": topology.skeleton.joint_count, "seq": 0}
        payload = json.dumps(topology_to_json(name, topology)).encode()
        self._mcap.add_message(ids["topology"], 0, payload, 0)
        self.flush()

    def write_frame(self, name: str, frame: Frame) -> None:
        st = self._stream(name)
        data = encode_frame(frame, st["joints"])
        ns = _ns(frame.t_device)
        self._mcap.add_message(st["ids"]["frames"], ns, data, ns, sequence=st["seq"] & 0xFFFFFFFF)
        st["seq"] += 1
        t = float(frame.t_device)
        if np.isfinite(t):
            self._last_t = t
            if self._last_flush_dev is None:
                self._last_flush_dev = t
        if (self._last_flush_dev is not None and t - self._last_flush_dev >= self._interval) \
                or self._clock() - self._last_flush_wall >= self._interval:
            self.flush()

    def write_event(self, name: str, event: dict) -> None:
        """A fault or status event (a JSON-serialisable dict); flushed at once."""
        st = self._stream(name)
        t = event.get("t_device", self._last_t)
        ns = _ns(t if isinstance(t, (int, float)) else self._last_t)
        self._mcap.add_message(st["ids"]["faults"], ns, json.dumps(event).encode(), ns)
        self.flush()

    def flush(self) -> None:
        self._fh.flush()
        self._last_flush_wall = self._clock()
        self._last_flush_dev = self._last_t if self._last_flush_dev is not None else None

    def close(self) -> None:
        """Write the summary and footer and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._mcap.finish()
        self._fh.close()

    def _stream(self, name: str) -> dict:
        if self._closed:
            raise ValueError("recording is closed")
        try:
            return self._streams[name]
        except KeyError:
            raise ValueError(f"no stream {name!r}: call add_stream first") from None


# ------------------------------------------------------------------------------ reader

@dataclass
class Recording:
    """streams : {name: (Topology, [Frame, …])} in the order they were added;
    events : fault/status dicts, each with ``stream`` and ``log_time_ns`` added;
    warnings : one line each (a torn tail, a missing footer, ignored topics)."""

    streams: dict[str, tuple[Topology, list[Frame]]] = field(default_factory=dict)
    events: list[dict] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    path: str = ""


class _Torn(Exception):
    pass


# A chunk's records are inflated at most this far, whatever its compressed data says: a chunk
# that declares 1 kB and inflates to 2 GiB is refused at its declared size plus one byte.
MAX_CHUNK_BYTES = 256 << 20


def _inflate(chunk: Chunk, where: str, pos: int) -> bytes:
    """The uncompressed records of ``chunk``, never more than it declares (FormatError past that)."""
    want = chunk.uncompressed_size
    if want > MAX_CHUNK_BYTES:
        raise FormatError(f"{where}: byte {pos}: a chunk of {want} bytes, over the limit of {MAX_CHUNK_BYTES}")
    if chunk.compression in ("", "none"):
        data = chunk.data
    elif chunk.compression == "zstd":
        with zstandard.ZstdDecompressor().stream_reader(chunk.data) as r:
            data = r.read(want + 1)
    elif chunk.compression == "lz4":
        data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=want + 1)
    else:
        raise FormatError(f"{where}: byte {pos}: chunk compression {chunk.compression[:20]!r} is not zstd or lz4")
    if len(data) != want:
        raise FormatError(f"{where}: byte {pos}: a chunk declares {want} bytes and inflates to "
                          f"{'more' if len(data) > want else len(data)}")
    return data


def _records(stream, where: str, strict):
    """The records of an MCAP stream, chunks broken up after a bounded inflate."""
    for record in StreamReader(stream, emit_chunks=True).records:
        if isinstance(record, Chunk):
            plain = Chunk(message_start_time=record.message_start_time, message_end_time=record.message_end_time,
                          uncompressed_size=record.uncompressed_size, uncompressed_crc=record.uncompressed_crc,
                          compression="", data=_inflate(record, where, strict.pos))
            yield from breakup_chunk(plain)
        else:
            yield record


class _StrictFile:
    """A file whose short reads raise, so a torn last record is never decoded as a short one."""

    def __init__(self, fh, size: int) -> None:
        self._fh = fh
        self._size = size
        self.pos = 0

    def read(self, n: int = -1) -> bytes:
        if n is not None and n > self._size - self.pos:
            raise _Torn()  # also spares allocating a garbage length
        data = self._fh.read(n)
        if n is not None and n >= 0 and len(data) < n:
            raise _Torn()
        self.pos += len(data)
        return data


def read_recording(path) -> Recording:
    """Read a recording, tolerating a file cut off at any byte (see the module docstring)."""
    where = os.fspath(path)
    rec = Recording(path=where)
    try:
        fh = open(where, "rb")
    except OSError as e:
        raise FormatError(f"{where}: cannot read: {e.strerror or e}") from None
    with fh:
        start = fh.read(len(_MCAP_MAGIC))
        if start != _MCAP_MAGIC[:len(start)]:
            raise FormatError(f"{where}: byte 0: not an MCAP recording (wrong magic)")
        if len(start) < len(_MCAP_MAGIC):
            rec.warnings.append(f"{where}: ends after {len(start)} bytes, before any record (an interrupted writer)")
            return rec
        fh.seek(0)
        size = os.fstat(fh.fileno()).st_size
        strict = _StrictFile(fh, size)
        channels: dict[int, tuple[str, str, str]] = {}  # id -> (stream, role, encoding)
        topo: dict[str, Topology] = {}
        frames: dict[str, list[Frame]] = {}
        ignored: set[str] = set()
        footer = False
        frame_count = 0
        try:
            for record in _records(strict, where, strict):
                if isinstance(record, Channel):
                    parts = record.topic.split("/")
                    if len(parts) == 3 and parts[0] == "" and parts[2] in ("topology", "frames", "faults"):
                        channels[record.id] = (parts[1], parts[2], record.message_encoding)
                    else:
                        ignored.add(record.topic)
                elif isinstance(record, Message):
                    ch = channels.get(record.channel_id)
                    if ch is None:
                        continue
                    _take_message(rec, where, strict.pos, ch, record, topo, frames)
                    frame_count += ch[1] == "frames"
                elif isinstance(record, Footer):
                    footer = True
        except _Torn:
            rec.warnings.append(f"{where}: cut off inside a record at byte {strict.pos} of {size} "
                                f"(an interrupted writer); kept the {frame_count} frames before it")
        except (McapError, struct.error, ValueError, UnicodeDecodeError) as e:
            raise FormatError(f"{where}: byte {strict.pos}: not a readable MCAP record ({e})") from None
        else:
            if not footer:
                rec.warnings.append(f"{where}: no footer, the writer did not close the file; "
                                    f"kept all {frame_count} frames")
    for name, fl in frames.items():
        if name not in topo:
            rec.warnings.append(f"{where}: stream {name!r} has frames but no topology; skipped")
    for name, tp in topo.items():
        rec.streams[name] = (tp, frames.get(name, []))
    if ignored:
        rec.warnings.append(f"{where}: ignored topics not in the animesh layout: {', '.join(sorted(ignored))}")
    return rec


def _take_message(rec, where, pos, ch, msg, topo, frames) -> None:
    name, role, encoding = ch
    if role == "frames":
        if encoding != FRAME_ENCODING:
            raise FormatError(f"{where}: byte {pos}: stream {name!r} frames use unknown encoding {encoding!r}")
        try:
            frame = decode_frame(msg.data)
        except ValueError as e:
            raise FormatError(f"{where}: byte {pos}: bad frame on stream {name!r}: {e}") from None
        tp = topo.get(name)
        if tp is not None and frame_joint_count(frame) not in (None, tp.skeleton.joint_count):
            raise FormatError(f"{where}: byte {pos}: frame on stream {name!r} has "
                              f"{frame_joint_count(frame)} joints, its topology {tp.skeleton.joint_count}")
        frames.setdefault(name, []).append(frame)
        return
    try:
        obj = json.loads(msg.data)
        if not isinstance(obj, dict):
            raise ValueError("not a JSON object")
        if role == "topology":
            if name in topo:
                return  # a repeated topology (a reconnect) keeps the first
            topo[name] = topology_from_json(obj)
        else:
            obj.setdefault("stream", name)
            obj.setdefault("log_time_ns", int(msg.log_time))
            rec.events.append(obj)
    except (ValueError, KeyError, TypeError, OverflowError, RecursionError) as e:
        what = "nested too deeply" if isinstance(e, RecursionError) else str(e)[:120]
        raise FormatError(f"{where}: byte {pos}: bad {role} message on stream {name!r}: {what}") from None


def frame_joint_count(frame: Frame) -> int | None:
    for a in (frame.rotations, frame.positions, frame.translations, frame.confidence):
        if a is not None:
            return int(np.shape(a)[0])
    return None


def _usable_frames(frames: list[Frame], units: float) -> tuple[list[Frame], np.ndarray, int]:
    """The frames a clip can be made of: a finite, plausible time, finite rotations and
    translations, plausible positions (NaN is a joint not seen), with their times on the play
    timeline (:func:`devices.timeline.play_times`: device restarts keep every frame). Returns (frames, times (F,),
    how many were left out)."""
    out = []
    for fr in frames:
        if implausible(fr.t_device, fr.positions, fr.translations, units) is not None:
            continue
        if any(a is not None and not np.all(np.isfinite(a)) for a in (fr.rotations, fr.translations, fr.confidence)):
            continue
        out.append(fr)
    times, _ = play_times(out)
    return out, times, len(frames) - len(out)


def recording_to_clip(rec: Recording, stream: str | None = None) -> Clip:
    """One stream as a Clip: times from 0 at its first frame; rotations-kind streams give
    local_rotations (identity where a frame has none), positions-kind streams give
    world_positions with identity rotations; translations default to the skeleton's offsets.
    ``clip.meta`` gets ``stream``, ``kind``, ``units``, ``up``, ``forward``, ``view`` (the
    device's natural view or None), ``t0`` (the first device time) and ``confidence`` (F, J)
    float32. Joints of a positions stream with confidence 0 are absent (NaN), also in recordings
    made before absent joints were written as NaN (a Leap hand out of view stored as zeros)."""
    if not rec.streams:
        raise FormatError(f"{rec.path or 'recording'}: holds no stream")
    if stream is None:
        stream = next(iter(rec.streams))
    if stream not in rec.streams:
        raise UserError(f"{rec.path or 'recording'}: no stream {stream!r} (streams: {', '.join(rec.streams)})")
    tp, frames = rec.streams[stream]
    frames, t, dropped = _usable_frames(frames, tp.units)
    if not frames:
        raise FormatError(f"{rec.path or 'recording'}: stream {stream!r} holds no usable frame")
    warnings = list(rec.warnings)
    if dropped:
        warnings.append(f"stream {stream!r}: left out {dropped} frames with a non-finite or implausible time "
                        "or value")
    sk = tp.skeleton
    j, f = sk.joint_count, len(frames)
    rot = np.zeros((f, j, 4))
    rot[..., 3] = 1.0
    tra = np.broadcast_to(sk.offset, (f, j, 3)).copy()
    conf = np.ones((f, j), dtype=np.float32)
    pos = np.full((f, j, 3), np.nan) if tp.kind == "positions" else None
    for i, fr in enumerate(frames):
        if fr.rotations is not None and tp.kind == "rotations":
            rot[i] = fr.rotations
        if fr.translations is not None:
            tra[i] = fr.translations
        if fr.confidence is not None:
            conf[i] = fr.confidence
        if pos is not None and fr.positions is not None:
            pos[i] = fr.positions
    t0 = float(t[0]) if f else 0.0  # the first frame's device time (the play timeline starts there)
    if pos is not None:
        pos = mark_absent(pos, conf)
    clip = Clip(skeleton=sk, times=t - t0, local_rotations=rot, local_translations=tra,
                name=stream, world_positions=pos, warnings=warnings)
    clip.meta.update(stream=stream, kind=tp.kind, units=tp.units, up=np.asarray(tp.up).copy(),
                     forward=np.asarray(tp.forward).copy(), t0=t0, confidence=conf, source=rec.path,
                     view=tp.view)
    return clip
