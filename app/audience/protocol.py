"""The audience view's wire format (what the page's audience.js reads), and ``[HOST:]PORT``.

Every message from the server is binary and starts with four ASCII bytes naming its kind; all
numbers are little-endian. The browser never sends anything (the server is read-only).

``AMC1`` the character: ``uint32 generation`` then a GLB (scenes.gltf_export, rest pose, no
animation). It is sent to a page when it connects and again after every edit; frames of another
generation are not sent to a page until it has the character they belong to.

``AMF1`` a frame (:data:`FRAME_HEADER` then the matrices)::

    0   4s       magic
    4   uint32   generation of the character the matrices pose
    8   float64  tick (the engine's tick count)
    16  float64  sent_ms: wall clock (Unix epoch, ms) when the engine published the tick
    24  float64  session time (s)
    32  uint32   J, joints
    36  uint32   flags: bit 0 the camera below is what the studio or kiosk shows
    40  float32  camera: eye (3), target (3), up (3), vertical field of view in degrees (1)
    80  float32  (J, 3, 4) skinning matrices (world · inverse bind), row-major, acting on columns

``AMT1`` a caption: ``uint32`` length then UTF-8 JSON ``{"character", "take", "performer",
"colour"}`` (colour "#rrggbb" or null).
"""
from __future__ import annotations

import json
import re
import struct
import time

import numpy as np

from animesh.engine.errors import UserError

DEFAULT_HOST = "127.0.0.1"
FRAME_HEADER = struct.Struct("<4sIdddII10f")
CHARACTER_MAGIC, FRAME_MAGIC, CAPTION_MAGIC = b"AMC1", b"AMF1", b"AMT1"
CAMERA_FLAG = 1
NO_CAMERA = (0.0,) * 10


def parse_listen(text: str) -> tuple[str, int]:
    """``"PORT"`` or ``"HOST:PORT"`` (``[::1]:PORT`` for IPv6) → (host, port); the host defaults
    to 127.0.0.1, port 0 picks a free one. Raises UserError on anything else."""
    m = re.fullmatch(r"(?:(\[[0-9A-Fa-f:]+\]|[0-9A-Za-z.-]+):)?(\d{1,5})", str(text).strip())
    if m is None or int(m.group(2)) > 65535:
        raise UserError(f"--audience {text!r}: give PORT or HOST:PORT (a port from 0 to 65535)")
    return (m.group(1) or DEFAULT_HOST).strip("[]"), int(m.group(2))


def frame_message(generation: int, tick: int, t: float, matrices: np.ndarray, camera=None) -> bytes:
    """One ``AMF1`` message. matrices : (J, 3, 4) float32; camera : (eye, target, up, fov_deg) or None."""
    mats = np.ascontiguousarray(matrices, np.float32)
    if camera is None:
        flags, cam = 0, NO_CAMERA
    else:
        eye, target, up, fov = camera
        flags, cam = CAMERA_FLAG, (*(float(x) for x in eye), *(float(x) for x in target),
                                   *(float(x) for x in up), float(fov))
    head = FRAME_HEADER.pack(FRAME_MAGIC, generation, float(tick), time.time() * 1e3, float(t),
                             len(mats), flags, *cam)
    return head + mats.tobytes()


def read_frame(data: bytes) -> dict:
    """The header fields and the (J, 3, 4) matrices of an ``AMF1`` message (tests, benchmarks)."""
    magic, gen, tick, sent_ms, t, j, flags, *cam = FRAME_HEADER.unpack_from(data)
    if magic != FRAME_MAGIC:
        raise ValueError(f"not a frame message: {magic!r}")
    mats = np.frombuffer(data, np.float32, offset=FRAME_HEADER.size).reshape(j, 3, 4)
    return {"generation": gen, "tick": int(tick), "sent_ms": sent_ms, "t": t, "flags": flags,
            "camera": cam, "matrices": mats}


def character_message(generation: int, glb: bytes) -> bytes:
    return CHARACTER_MAGIC + struct.pack("<I", generation) + glb


def caption_message(caption: dict) -> bytes:
    body = json.dumps(caption, separators=(",", ":")).encode("utf-8")
    return CAPTION_MAGIC + struct.pack("<I", len(body)) + body
