"""The memory the engine and the audience server's process share: the newest frame and the
server's figures, with no lock either side waits on.

The region is an anonymous file (``memfd_create`` on Linux, an unlinked temporary file
elsewhere) handed to the server process as an open descriptor: it has no name, so nothing is
left in ``/dev/shm`` or anywhere else when either process ends, however it ends. Layout
(little-endian)::

    0     uint64   seq of the newest frame (0: none yet)
    8     2 frame slots, each: uint64 stamp, uint32 length, 4 pad, capacity bytes
    ...   the figures: uint64 stamp, uint32 length, 4 pad, STATS_CAPACITY bytes (UTF-8 JSON)

Each slot is a seqlock: its writer makes the stamp odd, writes, then makes it even; a reader
copies the bytes and keeps them only when the stamp was the same even number before and after.
The engine writes frame ``n`` into slot ``n % 2`` and then publishes ``n``, so the reader copies
one slot while the writer fills the other; only a reader slower than a whole frame retries.
"""
from __future__ import annotations

import json
import mmap
import os
import struct
import tempfile

SEQ = struct.Struct("<Q")
SLOT_HEAD = struct.Struct("<QI4x")
FRAME_CAPACITY = 80 + 48 * 65536   # an AMF1 message of 65536 joints (pages never touched cost nothing)
STATS_CAPACITY = 16 * 1024
READ_TRIES = 8


def anonymous_file(size: int) -> int:
    """A descriptor of a ``size``-byte file with no name (the kernel frees it with its last user)."""
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("animesh-audience", os.MFD_CLOEXEC)
    else:  # no memfd: a temporary file unlinked at once has no name either
        with tempfile.TemporaryFile() as f:
            fd = os.dup(f.fileno())
    os.ftruncate(fd, size)
    return fd


class SharedFrames:
    """``SharedFrames(fd=None, capacity=FRAME_CAPACITY)``: the region on ``fd`` (None: a new one,
    ``fd`` then names it for the other process). The engine calls :meth:`write_frame`, the
    server :meth:`read_frame` and :meth:`write_stats`, the engine :meth:`read_stats`."""

    def __init__(self, fd: int | None = None, capacity: int = FRAME_CAPACITY) -> None:
        self.capacity = int(capacity)
        self._slot = SLOT_HEAD.size + self.capacity
        self._stats_at = SEQ.size + 2 * self._slot
        size = self._stats_at + SLOT_HEAD.size + STATS_CAPACITY
        self.fd = anonymous_file(size) if fd is None else fd
        self._map = mmap.mmap(self.fd, size)
        self._view = memoryview(self._map)
        self.seq = 0          # the writer's newest frame
        self._stats_stamp = 0

    # ------------------------------------------------------------------ the seqlocked slots
    def _write(self, at: int, stamp: int, data: bytes) -> int:
        SLOT_HEAD.pack_into(self._view, at, stamp + 1, len(data))   # odd: being written
        self._view[at + SLOT_HEAD.size: at + SLOT_HEAD.size + len(data)] = data
        SLOT_HEAD.pack_into(self._view, at, stamp + 2, len(data))
        return stamp + 2

    def _read(self, at: int, capacity: int) -> tuple[int, bytes | None]:
        for _ in range(READ_TRIES):
            stamp, n = SLOT_HEAD.unpack_from(self._view, at)
            if stamp & 1 or n > capacity:
                continue
            data = bytes(self._view[at + SLOT_HEAD.size: at + SLOT_HEAD.size + n])
            if SLOT_HEAD.unpack_from(self._view, at)[0] == stamp:
                return stamp, data
        return -1, None

    # ------------------------------------------------------------------ frames
    def write_frame(self, data: bytes) -> bool:
        """Make ``data`` the newest frame (False, nothing written, when it exceeds the capacity)."""
        if len(data) > self.capacity:
            return False
        n = self.seq + 1
        self._write(SEQ.size + (n % 2) * self._slot, 2 * (n // 2), data)
        SEQ.pack_into(self._view, 0, n)
        self.seq = n
        return True

    def newest_seq(self) -> int:
        return SEQ.unpack_from(self._view, 0)[0]

    def read_frame(self) -> tuple[int, bytes | None]:
        """(seq, bytes) of the newest frame; (0, None) before the first, (seq, None) when the
        writer overtook this reader on every try (it then reads the next one)."""
        for _ in range(READ_TRIES):
            n = self.newest_seq()
            if n == 0:
                return 0, None
            stamp, data = self._read(SEQ.size + (n % 2) * self._slot, self.capacity)
            # frame n was written with stamp 2·(n // 2) + 2: a later stamp is a newer frame's
            if data is not None and stamp == 2 * (n // 2) + 2:
                return n, data
        return self.newest_seq(), None

    # ------------------------------------------------------------------ the server's figures
    def write_stats(self, stats: dict) -> None:
        body = json.dumps(stats, separators=(",", ":")).encode()[:STATS_CAPACITY]
        self._stats_stamp = self._write(self._stats_at, self._stats_stamp, body)

    def read_stats(self) -> dict | None:
        stamp, body = self._read(self._stats_at, STATS_CAPACITY)
        if body is None or stamp == 0:
            return None
        try:
            return json.loads(body)
        except ValueError:
            return None

    def close(self) -> None:
        """Unmap and close the descriptor (the other process keeps its own)."""
        if self._map.closed:
            return
        self._view.release()
        self._map.close()
        os.close(self.fd)
