"""A small OSC 1.0 datagram codec (messages and bundles), tolerant of what bridges really send.

python-osc's dispatcher ignores messages whose address lacks the leading ``/`` (NI mate sends
those), so the OSC routes decode raw datagrams here. ``decode(datagram)`` returns a flat list of
:class:`Message` (bundles are flattened, their time tag carried on each message); a malformed
datagram raises :class:`OscError`, which the sources count as a fault.

Supported argument types: ``i f d s S h t c T F N I b m r`` (enough for every bridge in this
package; anything else is an error).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

BUNDLE_TAG = b"#bundle\x00"
IMMEDIATE = 1  # OSC time tag meaning "now"


class OscError(ValueError):
    """A datagram that is not valid OSC (the message says where it broke)."""


@dataclass
class Message:
    address: str
    args: tuple
    timetag: int = IMMEDIATE  # 64-bit NTP time tag of the enclosing bundle, IMMEDIATE otherwise


def _read_string(data: bytes, pos: int) -> tuple[str, int]:
    end = data.find(b"\x00", pos)
    if end < 0:
        raise OscError(f"unterminated string at byte {pos}")
    try:
        text = data[pos:end].decode("utf-8")
    except UnicodeDecodeError:
        raise OscError(f"string at byte {pos} is not UTF-8") from None
    # Strings are padded with 1..4 NULs to a multiple of four bytes.
    return text, (end + 4) & ~3


def _read_blob(data: bytes, pos: int) -> tuple[bytes, int]:
    if pos + 4 > len(data):
        raise OscError(f"blob size past the end at byte {pos}")
    (n,) = struct.unpack_from(">i", data, pos)
    if n < 0 or pos + 4 + n > len(data):
        raise OscError(f"blob of {n} bytes at byte {pos} runs past the end")
    return data[pos + 4: pos + 4 + n], pos + 4 + ((n + 3) & ~3)


_FIXED = {"i": (">i", 4), "f": (">f", 4), "d": (">d", 8), "h": (">q", 8), "t": (">Q", 8),
          "c": (">I", 4), "r": (">I", 4), "m": (">4s", 4)}
_NOARG = {"T": True, "F": False, "N": None, "I": float("inf")}


def decode_message(data: bytes, timetag: int = IMMEDIATE) -> Message:
    """One OSC message; the address may lack its leading slash."""
    address, pos = _read_string(data, 0)
    if pos >= len(data):
        return Message(address, (), timetag)  # no type tag string: an argument-less message
    if data[pos:pos + 1] != b",":
        raise OscError(f"address {address!r}: type tags do not start with ','")
    tags, pos = _read_string(data, pos)
    args = []
    for tag in tags[1:]:
        if tag in _FIXED:
            fmt, size = _FIXED[tag]
            if pos + size > len(data):
                raise OscError(f"address {address!r}: argument {tag!r} past the end at byte {pos}")
            (value,) = struct.unpack_from(fmt, data, pos)
            if tag == "c":
                value = chr(value)
            pos += size
        elif tag in ("s", "S"):
            value, pos = _read_string(data, pos)
        elif tag == "b":
            value, pos = _read_blob(data, pos)
        elif tag in _NOARG:
            value = _NOARG[tag]
        else:
            raise OscError(f"address {address!r}: unsupported type tag {tag!r}")
        args.append(value)
    return Message(address, tuple(args), timetag)


def decode(data: bytes, _depth: int = 0) -> list[Message]:
    """Messages in a datagram, bundles flattened in order."""
    if not data:
        raise OscError("empty datagram")
    if not data.startswith(BUNDLE_TAG):
        return [decode_message(data)]
    if _depth > 8:
        raise OscError("bundles nested more than 8 deep")
    if len(data) < 16:
        raise OscError("bundle shorter than its header")
    (timetag,) = struct.unpack_from(">Q", data, 8)
    out: list[Message] = []
    pos = 16
    while pos < len(data):
        if pos + 4 > len(data):
            raise OscError(f"bundle element size past the end at byte {pos}")
        (n,) = struct.unpack_from(">i", data, pos)
        if n <= 0 or pos + 4 + n > len(data):
            raise OscError(f"bundle element of {n} bytes at byte {pos} runs past the end")
        part = data[pos + 4: pos + 4 + n]
        if part.startswith(BUNDLE_TAG):
            out.extend(decode(part, _depth + 1))
        else:
            out.append(decode_message(part, timetag))
        pos += 4 + n
    return out


def _pad_string(text: str) -> bytes:
    raw = text.encode("utf-8") + b"\x00"
    return raw + b"\x00" * (-len(raw) % 4)


def encode_message(address: str, *args) -> bytes:
    """Encode a message; int → i, float → f, str → s, bytes → b, bool → T/F, None → N.

    The address is written as given, so a test can produce NI mate's slashless addresses."""
    tags = [","]
    body = []
    for a in args:
        if isinstance(a, bool):
            tags.append("T" if a else "F")
        elif a is None:
            tags.append("N")
        elif isinstance(a, int):
            tags.append("i")
            body.append(struct.pack(">i", a))
        elif isinstance(a, float):
            tags.append("f")
            body.append(struct.pack(">f", a))
        elif isinstance(a, str):
            tags.append("s")
            body.append(_pad_string(a))
        elif isinstance(a, (bytes, bytearray)):
            tags.append("b")
            body.append(struct.pack(">i", len(a)) + bytes(a) + b"\x00" * (-len(a) % 4))
        else:
            raise TypeError(f"cannot encode OSC argument of type {type(a).__name__}")
    return _pad_string(address) + _pad_string("".join(tags)) + b"".join(body)


def encode_bundle(elements: list[bytes], timetag: int = IMMEDIATE) -> bytes:
    """A bundle of already-encoded messages (or bundles)."""
    parts = [BUNDLE_TAG, struct.pack(">Q", timetag)]
    for e in elements:
        parts.append(struct.pack(">i", len(e)))
        parts.append(e)
    return b"".join(parts)


class UdpReceiver:
    """A thread that receives datagrams on ``(host, port)`` and hands each to
    ``handler(datagram: bytes, arrival: float)``. Port 0 picks a free port (see ``port``).
    The socket binds at construction, so a port in use fails at once with OSError.

    The thread blocks in one ``recv`` per datagram (no socket timeout: a timeout makes every
    receive a ``poll`` then a ``recv``, two GIL hand-offs instead of one) and stamps the
    arrival as soon as it returns. ``stop`` wakes it by shutting the socket down."""

    def __init__(self, handler, host: str = "127.0.0.1", port: int = 0, name: str = "osc") -> None:
        import socket
        self._handler = handler
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        except OSError:
            pass
        self._sock.bind((host, int(port)))
        self.host, self.port = self._sock.getsockname()[:2]
        self._name = name
        self._stop = False
        self._thread = None
        self.errors = 0

    def start(self) -> None:
        import threading
        self._thread = threading.Thread(target=self._run, name=f"{self._name} udp:{self.port}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import time
        recv, handler, clock = self._sock.recv, self._handler, time.monotonic
        while not self._stop:
            try:
                data = recv(65536)
            except OSError:
                if self._stop:
                    return
                self.errors += 1
                time.sleep(0.01)
                continue
            arrival = clock()
            if not data:  # stop()'s shutdown, or an empty datagram (not OSC: ignored)
                continue
            try:
                handler(data, arrival)
            except Exception:  # a decoder bug must not kill the listener
                self.errors += 1

    def stop(self) -> None:
        import socket
        self._stop = True
        try:  # wakes the blocked recv on Linux (it returns b""), though UDP reports ENOTCONN
            self._sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self._sock.close()
