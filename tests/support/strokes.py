"""The strokes of the modeling tests: an ellipse, a banana, a five-armed star, a hand
outline, an outline with a notch, a very thin sliver, a 5 000-point ellipse; and the degenerate
ones. Each is (N, 2) float64 in metres, counter-clockwise unless said otherwise."""
from __future__ import annotations

import numpy as np


def ellipse(n: int = 200, a: float = 0.4, b: float = 0.2, centre=(0.0, 0.0)) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.c_[centre[0] + a * np.cos(t), centre[1] + b * np.sin(t)]


def banana(n: int = 200, radius: float = 1.0) -> np.ndarray:
    """A crescent around a circle of ``radius`` from 27° to 153°, thickest in the middle."""
    s = np.linspace(0.0, 1.0, n // 2)
    ang = np.pi * (0.15 + 0.7 * s)
    half = 0.12 * np.sin(np.pi * s) ** 0.6 + 0.01
    c = np.c_[np.cos(ang), np.sin(ang)]
    return np.concatenate([c * (radius + half)[:, None], (c * (radius - half)[:, None])[::-1]])


def star(n: int = 200, arms: int = 5) -> np.ndarray:
    """Arms of length 1 around the origin, pointing at angles 2πk/arms."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.c_[np.cos(t), np.sin(t)] * (0.55 + 0.45 * np.cos(arms * t))[:, None]


FINGERS = [(150, 0.55), (105, 0.8), (88, 0.9), (72, 0.82), (55, 0.65)]   # (direction in degrees, length)


def finger_tips() -> np.ndarray:
    """(5, 2) where the fingers of :func:`hand` end (the middle of each tip's round end)."""
    out = []
    for ang, length in FINGERS:
        a = np.radians(ang)
        base = np.array([0.3 * np.cos(a), 0.2 * np.sin(a)])
        out.append(base + length * np.array([np.cos(a), np.sin(a)]))
    return np.array(out)


def hand() -> np.ndarray:
    """A palm and five fingers 0.15 wide (a union of shapes, as a person would trace a hand)."""
    import shapely
    from shapely.geometry import LineString, Point

    g = Point(0, 0).buffer(0.45).intersection(shapely.box(-0.5, -0.6, 0.5, 0.35)).buffer(0.05)
    for (ang, length), tip in zip(FINGERS, finger_tips()):
        a = np.radians(ang)
        base = np.array([0.3 * np.cos(a), 0.2 * np.sin(a)])
        g = g.union(LineString([base, tip]).buffer(0.075))
    return np.asarray(g.exterior.coords)[:-1][::-1].copy()    # shapely's exterior runs clockwise


def notch(n: int = 200) -> np.ndarray:
    """An ellipse 2.4 × 1.4 with a V cut into its top, down to y = 0.03."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    p = np.c_[1.2 * np.cos(t), 0.7 * np.sin(t)]
    x = p[:, 0]
    cut = (np.abs(x) < 0.3) & (p[:, 1] > 0)
    p[cut, 1] = 0.7 - 2.24 * (0.3 - np.abs(x[cut]))
    return p


def sliver(n: int = 300, width: float = 0.03) -> np.ndarray:
    """A lens 2 long and ``2 width`` across at its middle."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.c_[np.cos(t), width * np.sin(t)]


def figure_eight(n: int = 200) -> np.ndarray:
    """An outline that crosses itself at the origin."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.c_[np.sin(t), np.sin(t) * np.cos(t)]


def touching(per_side: int = 12) -> np.ndarray:
    """Two lobes whose outline touches itself: the corner at (0.5, 0) lies on the bottom side."""
    corners = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.75], [0.5, 0.0], [0.0, 0.75]])
    out = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        for k in range(per_side):
            out.append(a + (b - a) * k / per_side)
    return np.array(out)


GOOD = {
    "ellipse": ellipse(),
    "banana": banana(),
    "star": star(),
    "hand": hand(),
    "notch": notch(),
    "sliver": sliver(),
    "ellipse5000": ellipse(5000),
}


def cat_head(radius: float = 0.5) -> np.ndarray:
    """A round head with two pointed ears on top (a union, as a person would trace one)."""
    import shapely
    from shapely.geometry import Point, Polygon

    g = Point(0, 0).buffer(radius, 64)
    for side in (-1, 1):
        ear = Polygon([(side * 0.25 * radius, 0.7 * radius), (side * 0.95 * radius, 0.4 * radius),
                       (side * 0.75 * radius, 1.45 * radius)])
        g = g.union(ear)
    # a marker rounds the corners: the notches where the ears join and, less, the ear tips
    g = g.buffer(0.12 * radius).buffer(-0.12 * radius).buffer(-0.08 * radius).buffer(0.08 * radius)
    return np.asarray(g.exterior.coords)[:-1][::-1].copy()


def stick(radius: float = 0.05, ratio: float = 6.0, n: int = 240) -> np.ndarray:
    """A stadium ``ratio`` times as long as it is wide (2 radius), along x, centred at 0."""
    half = ratio * radius - radius            # the straight part's half-length
    per = max(n // 4, 8)
    a = np.linspace(-np.pi / 2, np.pi / 2, per, endpoint=False)
    b = np.linspace(np.pi / 2, 3 * np.pi / 2, per, endpoint=False)
    side = np.linspace(0.0, 1.0, per, endpoint=False)
    right = np.c_[half + radius * np.cos(a), radius * np.sin(a)]
    top = np.c_[half - 2 * half * side, np.full(per, radius)]
    left = np.c_[-half + radius * np.cos(b), radius * np.sin(b)]
    bottom = np.c_[-half + 2 * half * side, np.full(per, -radius)]
    return np.concatenate([right, top, left, bottom])


def noisy_circle(n: int = 400, radius: float = 0.1, noise: float = 0.02, seed: int = 1) -> np.ndarray:
    """A circle drawn with a shaky pen: radial noise of ``noise`` · radius on each point."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    r = radius * (1.0 + noise * rng.standard_normal(n))
    return np.c_[r * np.cos(t), r * np.sin(t)]


def sawtooth_circle(n: int = 600, radius: float = 0.1, tooth: float = 0.01) -> np.ndarray:
    """A circle traced by a pen whose samples alternate in and out by ``tooth`` · radius."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    r = radius * (1.0 + tooth * np.where(np.arange(n) % 2 == 0, 1.0, -1.0))
    return np.c_[r * np.cos(t), r * np.sin(t)]
