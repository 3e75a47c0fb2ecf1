"""Orthographic views for screen-space matching (paper §4.2) and the suggested view (the paper's
future work): which way the camera looks, which way is up, and the screen axes they give.

Screen axes: ``right = direction × up`` (normalised) and ``up' = right × direction``; the front
view (looking along −Z, +Y up) has screen right = +X, screen up = +Y.

The mirror (paper §4.2, "similar to looking in a mirror"): a camera looking at a performer who
faces it shows the performer's left hand on screen right; the performer, looking at the screen,
expects it on the left, as in a mirror. :func:`mirror_screen` is that flip of the screen x axis.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from animesh.engine.errors import UserError

__all__ = ["View", "VIEWS", "as_view", "suggest_view", "mirror_screen"]


@dataclass(frozen=True)
class View:
    """An orthographic camera: ``direction`` the camera looks along, ``up`` its up vector."""

    direction: tuple[float, float, float] = (0.0, 0.0, -1.0)
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)

    def matrix(self) -> np.ndarray:
        """(2, 3) float64, read-only: rows are the screen's right and up axes in world space."""
        return _screen_axes(tuple(map(float, self.direction)), tuple(map(float, self.up)))


@lru_cache(maxsize=256)
def _screen_axes(direction, up) -> np.ndarray:
    # Cached: the live loop asks for the same view every tick.
    d = np.asarray(direction, np.float64)
    d = d / np.linalg.norm(d)
    right = np.cross(d, np.asarray(up, np.float64))
    nr = np.linalg.norm(right)
    if nr < 1e-9:
        raise UserError(f"view up {up} is parallel to the view direction {direction}")
    right /= nr
    out = np.stack([right, np.cross(right, d)])
    out.setflags(write=False)
    return out


def mirror_screen(v: np.ndarray) -> np.ndarray:
    """Screen vectors (..., 2) float64 seen in a mirror: x negated (a new array)."""
    out = np.array(v, np.float64)
    out[..., 0] *= -1.0
    return out


VIEWS = {
    "front": View((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
    "back": View((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "side": View((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "top": View((0.0, -1.0, 0.0), (0.0, 0.0, -1.0)),
}


def _up_for(d: np.ndarray) -> tuple[float, float, float]:
    d = d / np.linalg.norm(d)
    return (0.0, 0.0, -1.0) if abs(d[1]) > 0.99 else (0.0, 1.0, 0.0)


def as_view(view) -> View:
    """A View from: None (front), a name (front/back/side/top), "X,Y,Z", a View, an object with
    ``.view_direction`` and ``.up`` (the renderer's Camera), a (direction, up) pair or a (3,)
    direction (up: +Y, or -Z when looking straight up or down)."""
    if view is None:
        return VIEWS["front"]
    if isinstance(view, View):
        return view
    if isinstance(view, str):
        key = view.strip().lower()
        if key in VIEWS:
            return VIEWS[key]
        try:
            d = np.array([float(x) for x in key.split(",")])
        except ValueError:
            d = np.zeros(0)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-12:
            raise UserError(f"view {view!r}: use front, back, side, top, auto or X,Y,Z")
        return View(tuple((d / np.linalg.norm(d)).tolist()), _up_for(d))
    if hasattr(view, "view_direction") and hasattr(view, "up"):
        return View(tuple(np.asarray(view.view_direction, float).tolist()), tuple(np.asarray(view.up, float).tolist()))
    try:
        arr = np.asarray(view, dtype=object)
        if arr.shape == (2,) or (arr.ndim == 2 and arr.shape[0] == 2):
            d, u = (_direction(x) for x in view)
            return View(tuple(d.tolist()), tuple(u.tolist()))
        d = _direction(view)
    except (TypeError, ValueError, OverflowError):
        raise UserError(f"view {str(view)[:60]!r}: use front, back, side, top, auto, X,Y,Z or [x, y, z] "
                        "(finite, not all zero)") from None
    return View(tuple(d.tolist()), _up_for(d))


def _direction(value) -> np.ndarray:
    """(3,) float64 from three finite numbers, not all zero (ValueError otherwise)."""
    d = np.asarray(value, float).reshape(3)
    if not np.all(np.isfinite(d)) or np.abs(d).max() > 1e12 or np.linalg.norm(d) < 1e-12:
        raise ValueError(value)
    return d


def _fibonacci_sphere(k: int) -> np.ndarray:
    i = np.arange(k) + 0.5
    z = 1.0 - 2.0 * i / k
    r = np.sqrt(1.0 - z * z)
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def suggest_view(positions, parent, samples: int = 512) -> tuple[View, float]:
    """The view direction maximising the sum of projected bone lengths of a tree.

    positions (N, 3), parent (N,). Searches a Fibonacci sphere of ``samples`` directions, then
    refines around the best in shrinking caps. Returns the View (facing the front: the direction
    has a non-positive z) and the score = projected / total bone length in [0, 1]."""
    positions = np.asarray(positions, np.float64)
    parent = np.asarray(parent, np.int64)
    c = np.nonzero(parent >= 0)[0]
    bones = positions[c] - positions[parent[c]]
    total = float(np.linalg.norm(bones, axis=1).sum())
    if total <= 0:
        return VIEWS["front"], 0.0
    sq = (bones * bones).sum(1)

    def score(dirs: np.ndarray) -> np.ndarray:
        along = bones @ dirs.T
        return np.sqrt(np.maximum(sq[:, None] - along * along, 0.0)).sum(0)

    dirs = _fibonacci_sphere(samples)
    s = score(dirs)
    best = dirs[int(np.argmax(s))]
    best_s = float(s.max())
    ring = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    for radius in (0.15, 0.05, 0.015, 0.005, 0.0015):
        a = np.cross(best, [1.0, 0, 0] if abs(best[0]) < 0.9 else [0, 1.0, 0])
        a /= np.linalg.norm(a)
        b = np.cross(best, a)
        cand = best + radius * (np.cos(ring)[:, None] * a + np.sin(ring)[:, None] * b)
        cand /= np.linalg.norm(cand, axis=1, keepdims=True)
        cs = score(cand)
        if cs.max() > best_s:
            best, best_s = cand[int(np.argmax(cs))], float(cs.max())
    # d and -d see the same lengths: look from the front (-z), then from the right.
    if best[2] > 1e-12 or (abs(best[2]) <= 1e-12 and best[0] > 0):
        best = -best
    return View(tuple(best.tolist()), _up_for(best)), best_s / total


DEVICE_FORWARD = np.array([0.0, 0.0, -1.0])  # a BVH performer faces +Z, seen by a device looking along -Z


def needs_mirror(device_forward, view) -> bool:
    """Whether a source must be mirrored to be seen "as in a mirror" from ``view``.

    A device that looks the way the view looks (a BVH's, or a camera in front of the performer)
    sees the performer's front, left hand on screen right: mirror it. A device that looks
    against the view (a Kinect looking along +Z at a performer who faces -Z, seen by the default
    camera from behind) already shows the left hand on screen left: leave it."""
    f = np.asarray(DEVICE_FORWARD if device_forward is None else device_forward, np.float64)
    return float(np.dot(f, as_view(view).direction)) > 0.0
