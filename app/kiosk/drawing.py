"""The drawing station ("draw it, then be it"): with ``[draw] enabled`` attract mode shows a
button; a touch (a touch screen gives mouse events) opens the drawing screen, where a child
draws closed outlines with a finger or the mouse — the first stroke is the body, each next one
a part that must touch what is drawn already — and presses "done" (the tick) or "again" (the
round arrow). Untouched for ``timeout_seconds`` it goes back to attract mode.

Every stroke is checked when the finger lifts, and a bad one (too small, not closed, crossing
itself, apart from the body) is dropped with a picture saying what to do instead, never an
error. On done app.kiosk.drawn makes the creature; until it is ready (about a second) the
paper shows sparkles going round the drawing and takes no input (:attr:`making`).

Strokes are frame pixels ((N, 2) float64, y down); the creature is drawn in the front view,
the canvas's height one metre (:meth:`DrawingStation.metres`).
"""
from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw

from animesh.app.kiosk import pictures as pics
from animesh.systems.modeling.stroke import StrokeError, clean_stroke

PAPER = (255, 252, 240)
DESK = (120, 170, 220)
PEN = (40, 44, 60)
PART_COLOURS = [(255, 122, 89), (47, 125, 255), (47, 208, 90), (255, 196, 40), (190, 90, 220), (40, 190, 200)]
OK_GREEN, NO_RED, AGAIN_BLUE = (60, 190, 90), (230, 70, 60), (70, 130, 230)
MIN_SIZE = 0.15     # a stroke's bounding box diagonal below this share of the canvas height is too small
MAX_GAP = 0.25      # ends further apart than this share of the stroke's size: not closed
TOUCH = 0.025       # a part within this share of the canvas height of the drawing touches it
MIN_STEP = 2.0      # pixels the pen must move before the next point is kept
MAX_POINTS = 2000   # a stroke longer than this keeps its first points (a finger left resting)
MAX_STROKES = 8     # the body and seven parts
REFUSAL_SECONDS = 2.5

# What the refusal picture says, in one word or two, under a drawing of what to do instead.
REFUSALS = {"small": "Bigger!", "open": "Close it!", "crossing": "No crossing!", "apart": "Touch the body!",
            "failed": "Try again!"}


class DrawingStation:
    """The drawing screen's state and picture for a frame ``width`` x ``height``; ``timeout``:
    seconds untouched before it closes."""

    def __init__(self, width: int, height: int, timeout: float = 45.0) -> None:
        self.w, self.h = int(width), int(height)
        self.timeout = float(timeout)
        self.active = False
        self.strokes: list[np.ndarray] = []
        self.pen: list[tuple[float, float]] | None = None
        self.touched = 0.0
        self.refusal = ""
        self.refusal_until = 0.0
        self.making = False  # the drawing is being made into a creature: no input, no timeout
        h = self.h
        m = int(0.04 * h)
        side = int(0.2 * h)
        # The invitation button on attract, bottom right; on the drawing screen a column of two
        # buttons at the right, the rest is paper.
        self.invite_box = (self.w - side - m, self.h - side - m, self.w - m, self.h - m)
        self.canvas = (m, m, self.w - side - 2 * m, self.h - m)
        x0 = self.w - side - m
        self.done_box = (x0, m, x0 + side, m + side)
        self.again_box = (x0, self.h - m - side, x0 + side, self.h - m)

    # ------------------------------------------------------------------ input
    @staticmethod
    def _inside(box, x: float, y: float) -> bool:
        return box[0] <= x <= box[2] and box[1] <= y <= box[3]

    def open(self, now: float) -> None:
        self.active, self.strokes, self.pen, self.touched, self.refusal = True, [], None, now, ""
        self.making = False

    def close(self) -> None:
        self.active, self.strokes, self.pen, self.refusal, self.making = False, [], None, "", False

    def pointer(self, kind: str, x: float, y: float, now: float, screen: str) -> str:
        """One mouse event (``kind`` "press", "drag" or "release"; frame pixels). Returns what
        happened: "open", "done", "again", "stroke", "refused" or ""."""
        if not self.active:
            if kind == "press" and screen in ("attract", "waiting") and self._inside(self.invite_box, x, y):
                self.open(now)
                return "open"
            return ""
        if self.making:
            return ""
        self.touched = now
        if kind == "press":
            if self._inside(self.done_box, x, y):
                return "done" if self.strokes else ""
            if self._inside(self.again_box, x, y):
                self.strokes, self.pen, self.refusal = [], None, ""
                return "again"
            if self._inside(self.canvas, x, y):
                self.pen = [(x, y)]
            return ""
        if self.pen is None:
            return ""
        x = min(max(x, self.canvas[0]), self.canvas[2])
        y = min(max(y, self.canvas[1]), self.canvas[3])
        last = self.pen[-1]
        if len(self.pen) < MAX_POINTS and math.hypot(x - last[0], y - last[1]) >= MIN_STEP:
            self.pen.append((x, y))
        if kind != "release":
            return ""
        stroke, self.pen = np.asarray(self.pen, np.float64), None
        why = self.check(stroke)
        if why:
            self.refuse(why, now)
            return "refused"
        self.strokes.append(stroke)
        return "stroke"

    def refuse(self, why: str, now: float) -> None:
        self.refusal, self.refusal_until = why, now + REFUSAL_SECONDS

    def check(self, stroke: np.ndarray) -> str:
        """"" for a stroke that can be a part, else why not: "small", "open", "crossing",
        "apart" (it touches nothing drawn before it)."""
        if len(stroke) < 8 or len(self.strokes) >= MAX_STROKES:
            return "small"
        size = float(np.linalg.norm(np.ptp(stroke, axis=0)))
        if size < MIN_SIZE * self.h:
            return "small"
        if np.linalg.norm(stroke[0] - stroke[-1]) > MAX_GAP * size:
            return "open"
        try:
            clean_stroke(self.metres(stroke))
        except StrokeError:
            return "crossing"
        if self.strokes and not self._touches(stroke):
            return "apart"
        return ""

    def _touches(self, stroke: np.ndarray) -> bool:
        """Whether the stroke's outline meets or overlaps what is drawn (the filled outlines,
        grown by TOUCH)."""
        mask = Image.new("L", (self.w, self.h), 0)
        d = ImageDraw.Draw(mask)
        grow = max(int(TOUCH * self.h), 1)
        for s in self.strokes:
            pts = [tuple(p) for p in s]
            d.polygon(pts, fill=255)
            d.line(pts + [pts[0]], fill=255, width=2 * grow)
        inner = Image.new("L", (self.w, self.h), 0)
        ImageDraw.Draw(inner).polygon([tuple(p) for p in stroke], fill=255)
        a, b = np.asarray(mask) > 0, np.asarray(inner) > 0
        ix = np.clip(stroke.astype(int), 0, [self.w - 1, self.h - 1])
        return bool((a & b).any() or a[ix[:, 1], ix[:, 0]].any())

    def update(self, now: float) -> bool:
        """Close the screen after ``timeout`` without a pointer event; returns whether it is
        still open. A finger down that stopped moving counts as untouched: a touch screen that
        lost a release (or a hand left resting on it) must not hold the kiosk on this screen."""
        if self.active and not self.making and now - self.touched > self.timeout:
            self.close()
        if self.refusal and now > self.refusal_until:
            self.refusal = ""
        return self.active

    def metres(self, stroke: np.ndarray) -> np.ndarray:
        """(N, 2) float64: frame pixels to the front view's plane, metres, y up, the canvas's
        middle at (0, 0.5) and its height 1 m."""
        c = self.canvas
        cx, cy, span = 0.5 * (c[0] + c[2]), 0.5 * (c[1] + c[3]), float(c[3] - c[1])
        s = np.asarray(stroke, np.float64)
        return np.stack([(s[:, 0] - cx) / span, 0.5 - (s[:, 1] - cy) / span], axis=1)

    # ------------------------------------------------------------------ pictures
    def invite(self, img: Image.Image, now: float) -> None:
        """The attract screen's button: a pencil drawing a wiggly creature, pulsing."""
        d = ImageDraw.Draw(img)
        x0, y0, x1, y1 = self.invite_box
        grow = 0.04 * (x1 - x0) * math.sin(2 * math.pi * now / 1.5)
        d.rounded_rectangle((x0 - grow, y0 - grow, x1 + grow, y1 + grow), radius=0.18 * (x1 - x0), fill=PAPER,
                            outline=PART_COLOURS[0], width=max(int(0.03 * (x1 - x0)), 2))
        _blob(d, (0.5 * (x0 + x1), 0.55 * (y0 + y1) + 0.45 * y1 - 0.5 * y1), 0.3 * (x1 - x0), PEN,
              max(int(0.035 * (x1 - x0)), 2), now)
        _pencil(d, x0 + 0.72 * (x1 - x0), y0 + 0.3 * (y1 - y0), 0.35 * (x1 - x0))

    def picture(self, now: float) -> Image.Image:
        """The drawing screen: paper, the strokes (each in the colour its part of the creature will
        have: what the child draws is what comes to life), the pen stroke in progress, the tick
        and the round arrow, a refusal picture when one is due."""
        img = pics.gradient(self.w, self.h, DESK, (90, 140, 200))
        d = ImageDraw.Draw(img)
        c = self.canvas
        d.rounded_rectangle(c, radius=int(0.03 * self.h), fill=PAPER)
        width = max(int(0.012 * self.h), 2)
        for i, s in enumerate(self.strokes):
            pts = [tuple(p) for p in s]
            colour = PART_COLOURS[i % len(PART_COLOURS)]
            fill = tuple(int(0.55 * v + 0.45 * 255) for v in colour)
            d.polygon(pts, fill=fill)
            d.line(pts + [pts[0]], fill=colour, width=width, joint="curve")
        if self.pen is not None and len(self.pen) > 1:
            d.line(self.pen, fill=PEN, width=width, joint="curve")
        if not self.strokes and self.pen is None:
            # Nothing drawn yet: a finger tracing a dotted round body shows what to do.
            t = (now / 3.0) % 1.0
            cx, cy, r = 0.5 * (c[0] + c[2]), 0.5 * (c[1] + c[3]), 0.25 * (c[3] - c[1])
            for k in range(24):
                a = 2 * math.pi * k / 24
                if k / 24 <= t:
                    p = (cx + r * math.cos(a), cy + 0.7 * r * math.sin(a))
                    d.ellipse((p[0] - width, p[1] - width, p[0] + width, p[1] + width), fill=(150, 150, 160))
            a = 2 * math.pi * t
            _finger(d, cx + r * math.cos(a), cy + 0.7 * r * math.sin(a), 0.12 * self.h)
        if self.making:
            self._sparkles(d, now)
        _button(d, self.done_box, OK_GREEN if self.strokes else (170, 190, 175), "tick")
        _button(d, self.again_box, AGAIN_BLUE, "again")
        if self.refusal:
            self._refusal(img, d)
        return img

    def _sparkles(self, d: ImageDraw.ImageDraw, now: float) -> None:
        """Stars in the parts' colours going round the drawing: it is coming to life."""
        pts = np.concatenate(self.strokes)
        (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        rx, ry = 0.5 * (x1 - x0) + 0.06 * self.h, 0.5 * (y1 - y0) + 0.06 * self.h
        for k in range(10):
            a = 2 * math.pi * (k / 10 + now / 2.5)
            r = (0.018 + 0.01 * math.sin(2 * math.pi * (now * 1.5 + k / 3))) * self.h
            x, y = cx + rx * math.cos(a), cy + ry * math.sin(a)
            star = [(x + (r if j % 2 == 0 else 0.4 * r) * math.cos(math.pi * j / 4),
                     y + (r if j % 2 == 0 else 0.4 * r) * math.sin(math.pi * j / 4)) for j in range(8)]
            d.polygon(star, fill=PART_COLOURS[k % len(PART_COLOURS)])

    def _refusal(self, img: Image.Image, d: ImageDraw.ImageDraw) -> None:
        c = self.canvas
        cw, ch = c[2] - c[0], c[3] - c[1]
        bw, bh = 0.7 * cw, 0.55 * ch
        x0, y0 = c[0] + (cw - bw) / 2, c[1] + (ch - bh) / 2
        d.rounded_rectangle((x0, y0, x0 + bw, y0 + bh), radius=0.08 * bh, fill=(255, 255, 255),
                            outline=NO_RED, width=max(int(0.02 * bh), 2))
        s = 0.22 * bh
        left, right, mid = (x0 + 0.27 * bw, y0 + 0.4 * bh), (x0 + 0.73 * bw, y0 + 0.4 * bh), y0 + 0.4 * bh
        w = max(int(0.04 * s), 2)
        why = self.refusal
        if why == "small":
            d.ellipse((left[0] - 0.25 * s, mid - 0.25 * s, left[0] + 0.25 * s, mid + 0.25 * s), outline=PEN, width=w)
            d.ellipse((right[0] - s, mid - s, right[0] + s, mid + s), outline=PEN, width=w)
        elif why == "open":
            d.arc((left[0] - s, mid - s, left[0] + s, mid + s), 40, 320, fill=PEN, width=w)
            d.ellipse((right[0] - s, mid - s, right[0] + s, mid + s), outline=PEN, width=w)
        elif why == "crossing":
            d.ellipse((left[0] - 0.5 * s, mid - s, left[0] + 0.5 * s, mid), outline=PEN, width=w)
            d.ellipse((left[0] - 0.5 * s, mid, left[0] + 0.5 * s, mid + s), outline=PEN, width=w)
            d.ellipse((right[0] - s, mid - 0.7 * s, right[0] + s, mid + 0.7 * s), outline=PEN, width=w)
        elif why == "apart":
            for x, gap in ((left[0], 0.45 * s), (right[0], 0.0)):
                d.ellipse((x - 0.9 * s, mid - 0.5 * s, x + 0.1 * s, mid + 0.5 * s), outline=PEN, width=w)
                d.ellipse((x + gap, mid - 0.2 * s, x + gap + 0.8 * s, mid + 0.2 * s), outline=PART_COLOURS[0], width=w)
        else:
            _blob(d, right, 0.9 * s, PEN, w, 0.0)
        _cross(d, left, 1.15 * s, NO_RED, w)
        _tick(d, (right[0] + 0.9 * s, mid + 0.7 * s), 0.5 * s, OK_GREEN, w)
        f = pics.font(int(0.16 * bh))
        text = REFUSALS.get(why, REFUSALS["failed"])
        tw = d.textlength(text, font=f)
        d.text((x0 + (bw - tw) / 2, y0 + 0.74 * bh), text, fill=pics.INK, font=f)


def _button(d: ImageDraw.ImageDraw, box, colour, icon: str) -> None:
    x0, y0, x1, y1 = box
    s = x1 - x0
    d.rounded_rectangle(box, radius=0.2 * s, fill=colour)
    c = (0.5 * (x0 + x1), 0.5 * (y0 + y1))
    w = max(int(0.08 * s), 3)
    if icon == "tick":
        _tick(d, (c[0] - 0.05 * s, c[1] + 0.12 * s), 0.3 * s, (255, 255, 255), w)
    else:  # a round arrow: start again
        r = 0.27 * s
        d.arc((c[0] - r, c[1] - r, c[0] + r, c[1] + r), 60, 360, fill=(255, 255, 255), width=w)
        tip = (c[0] + r, c[1])
        d.polygon([(tip[0] - 0.16 * s, tip[1] - 0.02 * s), (tip[0] + 0.16 * s, tip[1] - 0.02 * s),
                   (tip[0], tip[1] + 0.16 * s)], fill=(255, 255, 255))


def _tick(d: ImageDraw.ImageDraw, corner, s: float, colour, w: int) -> None:
    x, y = corner
    d.line([(x - 0.6 * s, y - 0.5 * s), (x, y), (x + s, y - 1.2 * s)], fill=colour, width=w, joint="curve")


def _cross(d: ImageDraw.ImageDraw, centre, s: float, colour, w: int) -> None:
    x, y = centre
    d.line([(x - 0.5 * s, y - 0.5 * s), (x + 0.5 * s, y + 0.5 * s)], fill=colour, width=w)
    d.line([(x - 0.5 * s, y + 0.5 * s), (x + 0.5 * s, y - 0.5 * s)], fill=colour, width=w)


def _blob(d: ImageDraw.ImageDraw, centre, r: float, colour, w: int, now: float) -> None:
    """A round creature with two arms and an eye: what a drawing may look like."""
    x, y = centre
    d.ellipse((x - r, y - 0.7 * r, x + r, y + 0.7 * r), outline=colour, width=w)
    wave = 0.2 * r * math.sin(2 * math.pi * now / 1.5)
    for sx in (-1, 1):
        d.ellipse((x + sx * 1.0 * r - 0.35 * r, y - 0.2 * r + sx * wave - 0.15 * r,
                   x + sx * 1.0 * r + 0.35 * r, y - 0.2 * r + sx * wave + 0.15 * r), outline=colour, width=w)
    d.ellipse((x + 0.2 * r, y - 0.35 * r, x + 0.4 * r, y - 0.15 * r), fill=colour)


def _pencil(d: ImageDraw.ImageDraw, x: float, y: float, s: float) -> None:
    """A pencil whose tip is at the bottom left, (x - 0.5 s, y + 0.5 s)."""
    a = np.array([x + 0.35 * s, y - 0.35 * s])
    b = np.array([x - 0.35 * s, y + 0.35 * s])
    n = np.array([0.1 * s, 0.1 * s])
    d.polygon([tuple(a - n), tuple(a + n), tuple(b + n), tuple(b - n)], fill=(255, 196, 40))
    tip = b + np.array([-0.15 * s, 0.15 * s])
    d.polygon([tuple(b - n), tuple(b + n), tuple(tip)], fill=(240, 210, 170))


def _finger(d: ImageDraw.ImageDraw, x: float, y: float, s: float) -> None:
    """A hand pointing down at (x, y) with one finger."""
    d.rounded_rectangle((x - 0.08 * s, y, x + 0.08 * s, y + 0.5 * s), radius=0.08 * s, fill=pics.SKIN,
                        outline=pics.INK, width=1)
    d.rounded_rectangle((x - 0.2 * s, y + 0.35 * s, x + 0.25 * s, y + 0.85 * s), radius=0.12 * s,
                        fill=pics.SKIN, outline=pics.INK, width=1)
