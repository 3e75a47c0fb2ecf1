"""Telemetry: per-system time per tick (p50, p99, max) and device-timestamp → posed-skin latency."""
from __future__ import annotations

from collections import defaultdict, deque

import numpy as np


class Telemetry:
    def __init__(self, window: int = 4096) -> None:
        self._times: dict[str, deque] = defaultdict(lambda: deque(maxlen=window))
        self._latency: deque = deque(maxlen=window)
        self.counters: dict[str, int] = defaultdict(int)

    def record(self, name: str, seconds: float) -> None:
        self._times[name].append(seconds)

    def record_latency(self, seconds: float) -> None:
        self._latency.append(seconds)

    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n

    @staticmethod
    def _stats(values) -> dict:
        a = np.asarray(values, np.float64) * 1e3
        if a.size == 0:
            return {"n": 0, "p50_ms": None, "p99_ms": None, "max_ms": None}
        return {"n": int(a.size), "p50_ms": round(float(np.percentile(a, 50)), 4),
                "p99_ms": round(float(np.percentile(a, 99)), 4), "max_ms": round(float(a.max()), 4)}

    def summary(self) -> dict:
        return {"systems": {k: self._stats(v) for k, v in sorted(self._times.items())},
                "latency": self._stats(self._latency), "counters": dict(self.counters)}

    def series(self, name: str) -> np.ndarray:
        return np.asarray(self._times.get(name, ()), np.float64)
