"""What the viewport paints on the character's mesh: the selected part tinted whole, the two
halves of a cut in two tints for a moment, hidden parts left out. A vertex belongs to the joint
that weighs most on it, so a part is the vertices of its sub-tree's joints."""
from __future__ import annotations

import numpy as np

from animesh.systems.render.shaders import MESH_COLOR

TINT_SELECTED = (1.0, 0.62, 0.16)
TINT_HALVES = ((0.25, 0.78, 1.0), (1.0, 0.35, 0.78))
TINT_STRENGTH = 0.6


def dominant_joints(skin) -> np.ndarray:
    """(V,) int64: the joint with the largest weight on each vertex."""
    if skin.vertex_count == 0:
        return np.zeros(0, np.int64)
    k = np.argmax(skin.weights, axis=1)
    return skin.joints[np.arange(skin.vertex_count), k].astype(np.int64)


class PartPaint:
    """The triangles and vertex colours to draw, cached until the skin, the tints or the
    hidden joints change (a frame that changes nothing reuses them)."""

    def __init__(self) -> None:
        self._skin = None    # the skin and level painted last (held: compared by identity)
        self._level = None
        self._dominant = np.zeros(0, np.int64)
        self._key = None
        self._out = None

    def paint(self, skin, joint_count: int, tints, hidden, level=None) -> tuple[np.ndarray, np.ndarray | None]:
        """skin; tints: [(joint indices, (r, g, b))] later ones over earlier; hidden: joint
        indices not drawn; level: a systems.render.lod Level to draw instead of the full mesh
        (or None). Returns (triangles (T', 3) int32, colors (V', 3) float32 or the skin's own
        colours when nothing is tinted), V' the level's vertices."""
        if self._skin is not skin:
            self._skin, self._dominant, self._key = skin, dominant_joints(skin), None
        key = (tuple((tuple(int(j) for j in js), tuple(c)) for js, c in tints), tuple(sorted(int(j) for j in hidden)))
        if key == self._key and level is self._level:
            return self._out
        self._level = level
        tris, colors, dominant = skin.triangles, skin.colors, self._dominant
        if level is not None:
            tris, dominant = level.triangles, dominant[level.keep]
            colors = None if colors is None else np.asarray(colors, np.float32)[level.keep]
        if tints:
            base = np.broadcast_to(np.asarray(MESH_COLOR, np.float32), (len(dominant), 3)) \
                if colors is None else np.asarray(colors, np.float32)
            colors = base.copy()
            for joints, rgb in tints:
                mask = np.zeros(joint_count, bool)
                mask[np.asarray(list(joints), np.int64)] = True
                on = mask[dominant]
                colors[on] = (1 - TINT_STRENGTH) * base[on] + TINT_STRENGTH * np.asarray(rgb, np.float32)
        if len(key[1]):
            mask = np.zeros(joint_count, bool)
            mask[np.asarray(key[1], np.int64)] = True
            gone = mask[dominant]
            tris = tris[~gone[tris].any(axis=1)]
        self._key, self._out = key, (tris, colors)
        return self._out


# The count-in's digits, drawn as seven segments (a b c d e f g: top, top right, bottom right,
# bottom, bottom left, top left, middle): crisp at any size, unlike a scaled bitmap font.
SEGMENTS = {"0": "abcdef", "1": "bc", "2": "abged", "3": "abgcd", "4": "fgbc", "5": "afgcd", "6": "afgedc",
            "7": "abc", "8": "abcdefg", "9": "abcdfg"}


def _segment_rects(x: float, y: float, h: float) -> dict[str, tuple[float, float, float, float]]:
    w, t = 0.55 * h, 0.13 * h
    m = y + h / 2
    return {"a": (x, y, x + w, y + t), "d": (x, y + h - t, x + w, y + h), "g": (x, m - t / 2, x + w, m + t / 2),
            "f": (x, y, x + t, m), "b": (x + w - t, y, x + w, m), "e": (x, m, x + t, y + h),
            "c": (x + w - t, m, x + w, y + h)}


def draw_count_in(draw_list, rect, text: str, colour: int, outline: int) -> tuple[float, float, float, float]:
    """Draw ``text`` (digits) large and centred in ``rect`` (x, y, w, h) on ``draw_list``
    (the foreground one: over everything), each segment outlined; returns the digits' box."""
    x, y, w, h = rect
    size = 0.42 * min(h, 1.6 * w)
    gap = 0.22 * size
    width = len(text) * 0.55 * size + (len(text) - 1) * gap
    x0, y0 = x + (w - width) / 2, y + (h - size) / 2
    edge = max(0.025 * size, 2.0)
    for k, ch in enumerate(text):
        rects = _segment_rects(x0 + k * (0.55 * size + gap), y0, size)
        for seg in SEGMENTS.get(ch, ""):
            a, b, c, d = rects[seg]
            draw_list.add_rect_filled((a - edge, b - edge), (c + edge, d + edge), outline, edge)
        for seg in SEGMENTS.get(ch, ""):
            a, b, c, d = rects[seg]
            draw_list.add_rect_filled((a, b), (c, d), colour, edge / 2)
    return x0, y0, width, size
