"""Capture: frames from a source, as the ingest system stores them."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Frame:
    """One frame from a source.

    t_device : device timestamp in seconds (the device's own clock), never rewritten;
    t_engine : when the source handed the frame over, on the clock it was polled with (a live
        source: its arrival clock; a recording: the engine time); the engine time the frame
        plays at is ingest's business (systems.capture), not this field;
    t_arrival : a live frame's arrival on its source's ``arrival_clock`` (seconds, monotonic),
        NaN for a recorded frame (it plays on the engine's timeline);
    positions : (J, 3) float64 joint positions in the source's units and axes, or None;
    rotations : (J, 4) float64 local joint rotations (x, y, z, w) relative to rest, or None;
    translations : (J, 3) float64 local translations (root motion), or None;
    confidence : (J,) float32 in [0, 1], or None for "all 1". A joint the device does not see
        (a hand out of view) is absent: confidence 0 and NaN positions (see :func:`mark_absent`)."""

    t_device: float
    t_engine: float = 0.0
    positions: np.ndarray | None = None
    rotations: np.ndarray | None = None
    translations: np.ndarray | None = None
    confidence: np.ndarray | None = None
    tick: int = -1
    t_arrival: float = float("nan")


def mark_absent(positions: np.ndarray, confidence: np.ndarray | None) -> np.ndarray:
    """``positions`` (J, 3) (or (F, J, 3)) with NaN where ``confidence`` (J,) (or (F, J)) is 0:
    an absent joint is absent, not a joint at the device's origin. A new array."""
    out = np.array(positions, dtype=np.float64)
    if confidence is not None:
        out[np.asarray(confidence) <= 0.0] = np.nan
    return out


def absent(positions: np.ndarray) -> np.ndarray:
    """(..., J) bool: the joints of ``positions`` (..., J, 3) that hold no position (NaN)."""
    return ~np.isfinite(np.asarray(positions, np.float64)).all(axis=-1)


@dataclass
class CaptureRing:
    """The latest frame per source and a ring of the last ``capacity`` frames."""

    capacity: int = 256
    latest: Frame | None = None
    frames: list = field(default_factory=list)
    total: int = 0

    def push(self, frame: Frame) -> None:
        self.latest = frame
        self.frames.append(frame)
        self.total += 1
        if len(self.frames) > self.capacity:
            del self.frames[: len(self.frames) - self.capacity]
