"""Serial puppet rigs: the framed binary protocol of ``docs/rig-protocol.md`` over pyserial.

Wire format (little-endian): each packet is COBS-encoded and followed by one 0x00 byte; a
decoded packet is ``u8 version (1) | u8 type | u16 seq | payload | u16 crc``, the CRC being
CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) over every byte
before it. Types: 1 HELLO (rig → host, JSON), 2 DATA (``u32 t_us | u16 raw[N]``), 3
REQUEST_HELLO (host → rig, empty).

:class:`SerialRigSource` never lets a bad byte out of its reader: garbage, a bad CRC, an unknown
type, a DATA that does not fit the HELLO and a sequence gap are counted (``status.faults``,
``status.last_fault``, and :attr:`SerialRigSource.counters` by kind) and the stream goes on. An
unplugged cable turns the source ``lost``; it reopens the port every ``retry_s`` and is live again
once the rig answers with a HELLO.
"""
from __future__ import annotations

import binascii
import errno
import json
import os
import struct
import termios
import threading
import time
from dataclasses import dataclass

import numpy as np

from animesh.components import quat
from animesh.components.skeleton import Skeleton
from animesh.devices.live import LiveSource
from animesh.devices.source import CONNECTING, LOST, Topology

VERSION = 1
HELLO, DATA, REQUEST_HELLO = 1, 2, 3
HEADER = struct.Struct("<BBH")
MAX_PACKET = 4096


class RigError(ValueError):
    """A packet or HELLO that breaks the protocol (the message says how)."""


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE; ``crc16(b"123456789") == 0x29B1``."""
    return binascii.crc_hqx(data, 0xFFFF)


def cobs_encode(data: bytes) -> bytes:
    """COBS: no 0x00 in the output; the caller appends the 0x00 delimiter."""
    out = bytearray()
    start = 0
    n = len(data)
    while True:
        zero = data.find(b"\x00", start, min(start + 254, n))
        if zero < 0:
            block = data[start:min(start + 254, n)]
            if len(block) == 254:
                out.append(0xFF)
                out += block
                start += 254
                continue
            out.append(len(block) + 1)
            out += block
            return bytes(out)
        out.append(zero - start + 1)
        out += data[start:zero]
        start = zero + 1


def cobs_decode(data: bytes) -> bytes:
    """Inverse of :func:`cobs_encode` (input without the delimiter); RigError if malformed."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise RigError("COBS block code 0")
        end = i + code
        if end > n:
            raise RigError("COBS block runs past the end of the packet")
        out += data[i + 1:end]
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def build_packet(ptype: int, seq: int, payload: bytes = b"", version: int = VERSION) -> bytes:
    """A complete framed packet: COBS(header | payload | crc) + b"\\x00"."""
    body = HEADER.pack(version, ptype, seq & 0xFFFF) + payload
    return cobs_encode(body + struct.pack("<H", crc16(body))) + b"\x00"


def parse_packet(decoded: bytes) -> tuple[int, int, bytes]:
    """(type, seq, payload) from a COBS-decoded packet; RigError for a short packet, a bad
    CRC or an unknown version."""
    if len(decoded) < HEADER.size + 2:
        raise RigError(f"packet of {len(decoded)} bytes is shorter than a header and CRC")
    body, (crc,) = decoded[:-2], struct.unpack("<H", decoded[-2:])
    if crc16(body) != crc:
        raise RigError(f"bad CRC {crc:#06x} (computed {crc16(body):#06x})")
    version, ptype, seq = HEADER.unpack_from(body)
    if version != VERSION:
        raise RigError(f"protocol version {version}, expected {VERSION}")
    return ptype, seq, body[HEADER.size:]


@dataclass
class RigHello:
    """A rig's HELLO: its name, skeleton and the raw → angle mapping of each joint.

    axis : (N, 3) unit rotation axes; raw_min, raw_max : (N,) float64; min_rad, max_rad : (N,)."""

    name: str
    skeleton: Skeleton
    axis: np.ndarray
    raw_min: np.ndarray
    raw_max: np.ndarray
    min_rad: np.ndarray
    max_rad: np.ndarray
    text: str = ""

    @classmethod
    def from_json(cls, text: str) -> "RigHello":
        try:
            doc = json.loads(text)
            name = str(doc["name"])
            joints = doc["joints"]
            if not isinstance(joints, list) or not joints:
                raise RigError("HELLO has no joints")
            names = [str(j["name"]) for j in joints]
            parent = [int(j["parent"]) for j in joints]
            offset = np.array([[float(v) for v in j["offset"]] for j in joints])
            axis = np.array([[float(v) for v in j["axis"]] for j in joints])
            raw_min = np.array([float(j["raw_min"]) for j in joints])
            raw_max = np.array([float(j["raw_max"]) for j in joints])
            min_deg = np.array([float(j["min_deg"]) for j in joints])
            max_deg = np.array([float(j["max_deg"]) for j in joints])
        except RigError:
            raise
        except (ValueError, KeyError, TypeError) as err:
            raise RigError(f"HELLO is not the documented JSON: {err}") from None
        if offset.shape != (len(names), 3) or axis.shape != (len(names), 3):
            raise RigError("HELLO offset and axis must have three numbers each")
        norm = np.linalg.norm(axis, axis=1)
        if np.any(norm < 1e-9) or not np.all(np.isfinite(axis)):
            raise RigError("HELLO has a zero or non-finite joint axis")
        if np.any(raw_max == raw_min):
            raise RigError("HELLO has a joint with raw_min == raw_max")
        try:
            skeleton = Skeleton(names, np.array(parent), offset)
        except ValueError as err:
            raise RigError(f"HELLO skeleton: {err}") from None
        return cls(name, skeleton, axis / norm[:, None], raw_min, raw_max,
                   np.radians(min_deg), np.radians(max_deg), text)

    @property
    def joint_count(self) -> int:
        return self.skeleton.joint_count

    def angles(self, raw: np.ndarray) -> np.ndarray:
        """(N,) raw readings → (N,) radians: linear from [raw_min, raw_max] onto
        [min, max], clamped to that range (a pot just past its calibration stays at the end)."""
        u = (np.asarray(raw, dtype=np.float64) - self.raw_min) / (self.raw_max - self.raw_min)
        return self.min_rad + np.clip(u, 0.0, 1.0) * (self.max_rad - self.min_rad)

    def rotations(self, raw: np.ndarray) -> np.ndarray:
        """(N,) raw readings → (N, 4) local rotations about each joint's axis."""
        return quat.from_axis_angle(self.axis, self.angles(raw))

    def topology(self) -> Topology:
        return Topology(self.skeleton, units=1.0, kind="rotations")


class PacketSplitter:
    """Bytes in, COBS-decoded packets out; an over-long run without a delimiter is garbage."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.overflows = 0

    def feed(self, data: bytes) -> list[bytes]:
        self._buf += data
        parts = self._buf.split(b"\x00")
        self._buf = bytearray(parts.pop())
        if len(self._buf) > MAX_PACKET:
            self._buf.clear()
            self.overflows += 1
        return [bytes(p) for p in parts if p]


class SerialRigSource(LiveSource):
    """A rig on a serial port (a path such as ``/dev/ttyACM0``, or a pty from the simulator).

    ``counters`` counts faults by kind: garbage (bad COBS or an over-long run), crc, version,
    type, hello (a bad HELLO), misfit (DATA not fitting the HELLO, or before any HELLO), gap
    (sequence gaps), reconnects."""

    def __init__(self, path: str, baudrate: int = 115200, name: str | None = None,
                 capacity: int = 4096, retry_s: float = 0.5) -> None:
        super().__init__(name or f"serial:{path}", Topology(Skeleton([], np.zeros(0), np.zeros((0, 3)))),
                         capacity)
        self.path = path
        self.baudrate = int(baudrate)
        self.retry_s = float(retry_s)
        self.hello: RigHello | None = None
        self.counters = dict.fromkeys(
            ("garbage", "crc", "version", "type", "hello", "misfit", "gap", "reconnects"), 0)
        self._thread: threading.Thread | None = None
        self._stop_evt = threading.Event()
        self._port = None

    # -- protocol ------------------------------------------------------------------------
    def _count(self, kind: str, why: str) -> None:
        self.counters[kind] += 1
        self.fault(why)

    def _send_request(self) -> None:
        port = self._port
        if port is not None:
            try:
                port.write(build_packet(REQUEST_HELLO, 0))
            except Exception as err:  # the next read reports the broken port
                self.fault(f"write failed: {err}")

    def handle_packet(self, encoded: bytes, arrival: float) -> None:
        """One delimited packet (still COBS-encoded) from the rig."""
        try:
            ptype, seq, payload = parse_packet(cobs_decode(encoded))
        except RigError as err:
            text = str(err)
            kind = "crc" if "CRC" in text else "version" if "version" in text else "garbage"
            self._count(kind, text)
            return
        if self._seq is not None:
            gap = (seq - self._seq - 1) & 0xFFFF
            if gap:
                self._count("gap", f"sequence gap of {gap} before packet {seq}")
                self.drop(gap)
        self._seq = seq
        if ptype == HELLO:
            self._on_hello(payload)
        elif ptype == DATA:
            self._on_data(payload, arrival)
        elif ptype == REQUEST_HELLO:
            self._count("type", "REQUEST_HELLO from the rig (host-only packet)")
        else:
            self._count("type", f"unknown packet type {ptype}")

    def _on_hello(self, payload: bytes) -> None:
        try:
            text = payload.decode("utf-8")
            if self.hello is not None and text == self.hello.text:
                return
            hello = RigHello.from_json(text)
        except (UnicodeDecodeError, RigError) as err:
            self._count("hello", f"bad HELLO: {err}")
            return
        self.hello = hello
        self.topology = hello.topology()
        with self._lock:
            self.clock.reset()
        self._t_last_raw = None

    def _on_data(self, payload: bytes, arrival: float) -> None:
        hello = self.hello
        if hello is None:
            self._count("misfit", "DATA before any HELLO")
            if arrival - self._asked > 0.25:
                self._asked = arrival
                self._send_request()
            return
        n = hello.joint_count
        if len(payload) != 4 + 2 * n:
            self._count("misfit", f"DATA of {len(payload)} bytes, HELLO declares {n} joints ({4 + 2 * n} bytes)")
            return
        (t_us,) = struct.unpack_from("<I", payload)
        raw = np.frombuffer(payload, dtype="<u2", count=n, offset=4)
        # u32 microseconds wrap after 71.6 minutes: unwrap, but a small step back stays out of order.
        if self._t_last_raw is not None and t_us < self._t_last_raw and self._t_last_raw - t_us > 1 << 31:
            self._wraps += 1
        self._t_last_raw = t_us
        t_device = (t_us + (self._wraps << 32)) * 1e-6
        self.emit(t_device, arrival, rotations=hello.rotations(raw))

    # -- reader thread -------------------------------------------------------------------
    def _start(self) -> None:
        self._stop_evt.clear()
        self._thread = threading.Thread(target=self._run, name=f"rig {self.path}", daemon=True)
        self._thread.start()

    def _stop(self) -> None:
        self._stop_evt.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None

    def port_problem(self) -> str | None:
        """Why the path can never be this rig's port (it exists and is not a terminal device:
        ``/dev/null``, a regular file), or None. A missing path is not a problem: the rig may be
        plugged in later."""
        try:
            fd = os.open(self.path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
        except FileNotFoundError:
            return None
        except OSError as err:
            return None if err.errno in (errno.EACCES, errno.EBUSY) else f"cannot open {self.path}: {err.strerror}"
        try:
            termios.tcgetattr(fd)
        except termios.error:
            return f"{self.path} is not a serial port"
        finally:
            os.close(fd)
        return None

    def _open_port(self):
        import serial
        return serial.Serial(self.path, self.baudrate, timeout=0.05)

    def _run(self) -> None:
        first = True
        while not self._stop_evt.is_set():
            try:
                self._port = self._open_port()
            except Exception as err:
                self.link(False, CONNECTING if first else LOST, f"cannot open {self.path}: {err}")
                self._stop_evt.wait(self.retry_s)
                continue
            if not first:
                self.counters["reconnects"] += 1
            first = False
            self._seq = None
            self._t_last_raw = None
            self._wraps = 0
            self._asked = time.monotonic()
            with self._lock:
                self.clock.reset()
            self.link(True)
            splitter = PacketSplitter()
            self._send_request()
            reason = "closed"
            try:
                while not self._stop_evt.is_set():
                    data = self._port.read(max(1, self._port.in_waiting))
                    if not data:
                        continue
                    arrival = time.monotonic()
                    before = splitter.overflows
                    for packet in splitter.feed(data):
                        self.handle_packet(packet, arrival)
                    if splitter.overflows != before:
                        self._count("garbage", f"over {MAX_PACKET} bytes without a delimiter")
            except Exception as err:
                reason = f"port lost: {err}"
            try:
                self._port.close()
            except Exception:
                pass
            self._port = None
            if not self._stop_evt.is_set():
                self.link(False, LOST, reason)
                self._stop_evt.wait(self.retry_s)

    _seq: int | None = None
    _t_last_raw: int | None = None
    _wraps = 0
    _asked = 0.0
