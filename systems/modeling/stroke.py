"""The stroke a user draws, made into an outline the rest of modeling can trust.

A stroke is a list of 2D points in the view plane (metres). It may be drawn either way round and
need not be closed: the outline runs from the last point back to the first. A stroke that
overshoots its start (the pen went on past where it began) is trimmed at the crossing. What is
refused, with one line saying why: too few points, non-finite numbers, an outline that touches or
crosses itself, one that encloses almost no area.

What is left is smoothed along its length over 0.25 % of the stroke's size (or 1.5 of the pen's samples, up to 0.6 %), so pen noise and a
sawtooth of samples go before triangulation (:func:`smooth_outline`). The outline is then
resampled at a spacing along its length (RigMesh resamples the stroke
the same way before triangulating, so the triangulation and the axis do not depend on how fast the
pen moved).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from animesh.engine.errors import UserError

MIN_POINTS = 8           # fewer is a click or a dash, not an outline
MAX_COORDINATE_M = 1e3  # a stroke drawn in a view: beyond a kilometre it is garbage (and overflows)
MIN_AREA_RATIO = 1e-4    # enclosed area / size² below this is a line, not a shape
DECIMATE = 1e-3          # points closer than this share of the size to the last kept one are jitter
SMOOTHING = 0.0025       # the stroke is smoothed over this share of its size (pen noise is finer)
PEN_STEPS = 1.5          # or over this many of the pen's samples, if more: a sample's jitter goes,
MAX_SMOOTHING = 0.006    # but never over more than this share (a sparse stroke's samples are not noise)
MAX_SMOOTHED_POINTS = 6000
OVERSHOOT_SHARE = 0.2    # how far into each end (share of the points) an overshoot is looked for


class StrokeError(UserError):
    """A stroke that cannot become a part; the message says why in one line."""


@dataclass
class Outline:
    """points : (M, 2) float64, counter-clockwise, the last point not repeating the first;
    size : diagonal of the stroke's bounding box; gap : distance between the stroke's ends as
    given (0 for a closed one); reversed : it was drawn clockwise; trimmed : an overshoot was cut."""

    points: np.ndarray
    size: float
    gap: float
    reversed: bool = False
    trimmed: bool = False

    @property
    def perimeter(self) -> float:
        return float(np.linalg.norm(np.roll(self.points, -1, axis=0) - self.points, axis=1).sum())

    @property
    def area(self) -> float:
        return signed_area(self.points)


def signed_area(p: np.ndarray) -> float:
    """Shoelace area of a closed polygon (M, 2): positive when counter-clockwise."""
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def as_points(points) -> np.ndarray:
    """(N, 2) float64 from a JSON-like list of [x, y] pairs; StrokeError if it is not one."""
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise StrokeError("a stroke is a list of [x, y] points") from None
    if p.ndim != 2 or p.shape[1] != 2:
        raise StrokeError(f"a stroke is a list of [x, y] points, got an array of shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise StrokeError("the stroke has a point that is not a finite number")
    if np.any(np.abs(p) > MAX_COORDINATE_M):
        i = int(np.argmax(np.any(np.abs(p) > MAX_COORDINATE_M, axis=1)))
        raise StrokeError(f"point {i} of the stroke lies beyond ±{MAX_COORDINATE_M:g} m of the view's centre")
    return p


def _decimate(p: np.ndarray, step: float) -> np.ndarray:
    keep = [0]
    last = p[0]
    for i in range(1, len(p)):
        if np.linalg.norm(p[i] - last) > step:
            keep.append(i)
            last = p[i]
    return p[keep]


def _crossing(a0, a1, b0, b1):
    """Segments a0→a1 (H, 2) against b0→b1 (T, 2): (H, T) parameters s, t and a hit mask for
    proper crossings (both parameters strictly inside)."""
    da = (a1 - a0)[:, None, :]
    db = (b1 - b0)[None, :, :]
    w = b0[None, :, :] - a0[:, None, :]
    den = da[..., 0] * db[..., 1] - da[..., 1] * db[..., 0]
    ok = np.abs(den) > 1e-300
    den = np.where(ok, den, 1.0)
    s = (w[..., 0] * db[..., 1] - w[..., 1] * db[..., 0]) / den
    t = (w[..., 0] * da[..., 1] - w[..., 1] * da[..., 0]) / den
    return s, t, ok & (s > 0) & (s < 1) & (t > 0) & (t < 1)


def trim_overshoot(p: np.ndarray) -> tuple[np.ndarray, bool]:
    """A stroke (N, 2) whose end crosses its beginning, cut at the crossing nearest the ends:
    the crossing point, then the points between the two crossed segments. (p, False) when the
    ends do not cross."""
    n = len(p)
    k = max(int(OVERSHOOT_SHARE * n), 2)
    head = np.arange(0, min(k, n - 1))
    tail = np.arange(max(n - 1 - k, 0), n - 1)
    s, t, hit = _crossing(p[head], p[head + 1], p[tail], p[tail + 1])
    if not hit.any():
        return p, False
    hi, ti = np.nonzero(hit)
    # The crossing that cuts off the least: nearest the start on the head, nearest the end on the tail.
    best = int(np.argmin(head[hi] + (n - 1 - tail[ti])))
    i, j = int(head[hi[best]]), int(tail[ti[best]])
    if j - i < MIN_POINTS:
        return p, False
    x = p[i] + s[hi[best], ti[best]] * (p[i + 1] - p[i])
    return np.concatenate([x[None], p[i + 1:j + 1]]), True


def clean_stroke(points) -> Outline:
    """The outline of a stroke (any direction, open or closed), counter-clockwise, not yet
    resampled. Raises StrokeError for a stroke that cannot be a part."""
    p = as_points(points)
    if len(p) < MIN_POINTS:
        raise StrokeError(f"a stroke needs at least {MIN_POINTS} points to outline a shape, got {len(p)}")
    size = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    if size <= 0.0:
        raise StrokeError("the stroke's points are all in one place")
    gap = float(np.linalg.norm(p[-1] - p[0]))
    p = _decimate(p, DECIMATE * size)
    if len(p) > 2 and np.linalg.norm(p[-1] - p[0]) <= DECIMATE * size:
        p = p[:-1]                     # closed by hand: drop the repeated start
        gap = 0.0
    p, trimmed = trim_overshoot(p)
    if trimmed:
        gap = 0.0
    if len(p) < MIN_POINTS:
        raise StrokeError(f"a stroke needs at least {MIN_POINTS} distinct points to outline a shape, got {len(p)}")
    area = signed_area(p)
    if abs(area) < MIN_AREA_RATIO * size * size:
        _check_lobes(p, MIN_AREA_RATIO * size * size)
        raise StrokeError(f"the stroke encloses almost no area ({abs(area):.3g} m² for a size of {size:.3g} m): "
                          "draw a closed outline")
    check_simple(p)
    rev = area < 0
    if rev:
        p = p[::-1].copy()
    pen_step = float(np.median(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    p = smooth_outline(p, float(np.clip(PEN_STEPS * pen_step, SMOOTHING * size, MAX_SMOOTHING * size)))
    check_simple(p, "the smoothed stroke")
    return Outline(np.ascontiguousarray(p), size, gap, reversed=rev, trimmed=trimmed)


def smooth_outline(p: np.ndarray, sigma: float) -> np.ndarray:
    """The closed polygon p (M, 2) resampled at a third of ``sigma`` (m) and smoothed by a
    Gaussian of width ``sigma`` along its length: pen noise and a sawtooth of samples shorter
    than that go, a shape's features larger than it stay (a circle of radius r shrinks by
    σ²/2r). (M', 2) float64, same orientation."""
    perimeter = float(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1).sum())
    if sigma <= 0 or perimeter <= 0:
        return p
    count = int(np.clip(np.ceil(3.0 * perimeter / sigma), 64, MAX_SMOOTHED_POINTS))
    q = resample(p, count)
    step = perimeter / count
    half = int(np.ceil(3.0 * sigma / step))
    if half < 1:
        return q
    x = np.arange(-half, half + 1) * step
    kernel = np.exp(-0.5 * (x / sigma) ** 2)
    kernel /= kernel.sum()
    wrapped = np.concatenate([q[-half:], q, q[:half]]) if half < count else np.tile(q, (3, 1))
    if half >= count:
        return p
    out = np.stack([np.convolve(wrapped[:, k], kernel, mode="valid") for k in range(2)], axis=1)
    return out


def _check_lobes(p: np.ndarray, tiny: float) -> None:
    """A stroke whose signed area cancels out (a figure eight) is refused for crossing itself,
    not for enclosing nothing."""
    import shapely

    if shapely.area(shapely.make_valid(shapely.Polygon(p))) >= tiny:
        check_simple(p)


def check_simple(p: np.ndarray, what: str = "the stroke") -> None:
    """StrokeError unless the closed polygon (M, 2) is simple (no self-touching or crossing)."""
    import shapely

    poly = shapely.Polygon(p)
    if shapely.is_valid(poly):
        return
    reason = shapely.is_valid_reason(poly)
    where = ""
    if "[" in reason and reason.endswith("]"):
        try:
            x, y = (round(float(v), 6) + 0.0 for v in reason[reason.index("[") + 1:-1].split()[:2])
            where = f" near ({x:.3g}, {y:.3g})"
        except ValueError:
            where = ""
    raise StrokeError(f"{what} touches or crosses itself{where}: draw an outline that does not "
                      "(open strokes are closed by a straight line from the last point to the first)")


def resample(p: np.ndarray, count: int) -> np.ndarray:
    """``count`` points (count, 2) at equal arc length along the closed polygon p (M, 2),
    starting at p[0]."""
    q = np.concatenate([p, p[:1]])
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    at = np.arange(count) * (s[-1] / count)
    x = np.interp(at, s, q[:, 0])
    y = np.interp(at, s, q[:, 1])
    return np.stack([x, y], axis=1)
