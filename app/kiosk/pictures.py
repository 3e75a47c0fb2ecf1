"""The kiosk's pictures, drawn with Pillow: the invitation of attract mode, the full-screen
"come closer" and "taking a nap" pictures, the dwell countdown ring, the choosing cue ("Freeze!"),
the hints at the edge for a child too far or too near, and each performer's mirror figure. Pictures, not text: the youngest visitors cannot read, so every message is a
drawing first and a short line second.

Every function draws into a PIL image of the frame's size (``ImageDraw`` on RGB) or returns
one; sizes are fractions of the frame's height, so any resolution looks the same. Static
pictures are cached by size and animation phase (:class:`Pictures`).
"""
from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw, ImageFont

SKIN = (246, 204, 168)
SHIRT = (255, 122, 89)
TROUSERS = (70, 96, 160)
INK = (40, 44, 60)
NIGHT_TOP, NIGHT_BOTTOM = (10, 22, 58), (34, 62, 118)
DAY_TOP, DAY_BOTTOM = (255, 236, 190), (255, 196, 140)
MOON = (255, 233, 138)
CREATURE = (214, 120, 100)
PANEL = (255, 255, 255)
SUPER = 2  # full-screen pictures are drawn this much larger and scaled down (smooth edges)


def font(px: int):
    """Pillow's own scalable font at ``px`` pixels (the bitmap default where FreeType is missing)."""
    try:
        return ImageFont.load_default(size=max(int(px), 8))
    except TypeError:  # Pillow without FreeType
        return ImageFont.load_default()


def gradient(w: int, h: int, top, bottom) -> Image.Image:
    t = np.linspace(0.0, 1.0, h)[:, None, None]
    rows = (np.asarray(top, np.float64) * (1 - t) + np.asarray(bottom, np.float64) * t).astype(np.uint8)
    return Image.fromarray(np.repeat(rows, w, axis=1), "RGB")


def _line(d: ImageDraw.ImageDraw, a, b, colour, width: float) -> None:
    w = max(int(width), 1)
    d.line([tuple(a), tuple(b)], fill=colour, width=w)
    r = w / 2
    for p in (a, b):
        d.ellipse((p[0] - r, p[1] - r, p[0] + r, p[1] + r), fill=colour)


def child(d: ImageDraw.ImageDraw, x: float, y: float, size: float, wave: float = 0.0, arms_up: bool = False) -> None:
    """A smiling child standing with their feet at (x, y), ``size`` pixels tall; ``wave`` in
    [-1, 1] swings the right arm (raised); ``arms_up`` raises both."""
    s = size
    head_r = 0.12 * s
    neck = (x, y - 0.70 * s)
    hip = (x, y - 0.38 * s)
    limb = 0.075 * s
    for sx in (-1, 1):  # legs
        _line(d, (x + sx * 0.06 * s, hip[1]), (x + sx * 0.11 * s, y - 0.02 * s), TROUSERS, limb)
        d.ellipse((x + sx * 0.11 * s - 0.06 * s, y - 0.05 * s, x + sx * 0.11 * s + 0.06 * s, y + 0.01 * s), fill=INK)
    d.rounded_rectangle((x - 0.14 * s, neck[1] - 0.01 * s, x + 0.14 * s, hip[1] + 0.03 * s), radius=0.06 * s,
                        fill=SHIRT)
    shoulder_y = neck[1] + 0.03 * s
    for sx in (-1, 1):  # arms
        if arms_up or (sx == 1 and wave != 0.0):
            ang = math.radians(150 + (20 * wave if sx == 1 and not arms_up else 0))
        else:
            ang = math.radians(20)
        sh = (x + sx * 0.13 * s, shoulder_y)
        hand = (sh[0] + sx * math.sin(ang) * 0.30 * s, sh[1] - math.cos(ang) * 0.30 * s)
        _line(d, sh, hand, SHIRT, limb)
        d.ellipse((hand[0] - 0.045 * s, hand[1] - 0.045 * s, hand[0] + 0.045 * s, hand[1] + 0.045 * s), fill=SKIN)
    hx, hy = x, neck[1] - head_r * 0.95
    d.ellipse((hx - head_r, hy - head_r, hx + head_r, hy + head_r), fill=SKIN)
    hair = (hx - head_r * 1.02, hy - head_r * 1.05, hx + head_r * 1.02, hy + head_r * 0.5)
    d.chord(hair, 180, 360, fill=(120, 72, 44))
    e = 0.028 * s
    for sx in (-1, 1):
        d.ellipse((hx + sx * 0.045 * s - e / 2, hy - e / 2, hx + sx * 0.045 * s + e / 2, hy + e / 2), fill=INK)
    d.arc((hx - 0.06 * s, hy - 0.02 * s, hx + 0.06 * s, hy + 0.07 * s), 20, 160, fill=INK, width=max(int(0.018 * s), 1))


def footprints(d: ImageDraw.ImageDraw, points, size: float, colour, lit: int = -1) -> None:
    """Pairs of footprints at ``points`` (x, y) in walking order, each ``size`` px long (a
    list, one per pair); the pair ``lit`` is drawn in full colour, the others paler."""
    for i, ((x, y), s) in enumerate(zip(points, size)):
        c = colour if i == lit or lit < 0 else tuple(int(0.55 * v + 0.45 * 255) for v in colour)
        for sx, dy in ((-1, 0.0), (1, -0.35)):
            fx, fy = x + sx * 0.28 * s, y + dy * s
            d.ellipse((fx - 0.22 * s, fy - 0.5 * s, fx + 0.22 * s, fy + 0.2 * s), fill=c)
            for k in range(4):
                tx = fx - 0.15 * s + k * 0.1 * s
                d.ellipse((tx - 0.06 * s, fy - 0.72 * s, tx + 0.06 * s, fy - 0.6 * s), fill=c)


def ring(d: ImageDraw.ImageDraw, centre, radius: float, progress: float, colour) -> None:
    """The dwell countdown: a pale full ring and, over it, ``progress`` (0..1) of it in the
    performer's colour, clockwise from the top."""
    x, y = centre
    w = max(int(radius * 0.22), 3)
    box = (x - radius, y - radius, x + radius, y + radius)
    d.ellipse(box, outline=(235, 235, 235), width=max(w // 3, 2))
    if progress > 0:
        d.arc(box, -90, -90 + 360 * min(progress, 1.0), fill=tuple(colour), width=w)


def freeze_cue(h: int, phase: float, progress: float, colour, text: str = "Freeze!") -> Image.Image:
    """The choosing cue (RGBA, about a fifth of the frame's height ``h`` tall): a drawn child
    who dances, then stops dead inside a countdown ring, and one short word. While the real
    child holds still (``progress`` > 0, 0..1) the drawn one stays frozen and the ring fills in
    ``colour``; otherwise it shows the dance and the stop again, every 2 s (``phase`` 0..1)."""
    ph = int(0.2 * h) * SUPER
    pw = int(2.3 * ph)
    img = Image.new("RGBA", (pw, ph), (0, 0, 0, 0))
    d = ImageDraw.Draw(img)
    d.rounded_rectangle((0, 0, pw - 1, ph - 1), radius=int(0.25 * ph), fill=PANEL + (230,))
    cx, cy, r = 0.5 * ph, 0.5 * ph, 0.42 * ph
    frozen = progress > 0.0 or phase >= 0.5
    dance = 0.0 if frozen else math.sin(4 * math.pi * phase)
    box = (cx - r, cy - r, cx + r, cy + r)
    d.ellipse(box, outline=(215, 215, 215), width=max(int(0.05 * ph), 2))
    if progress > 0:
        d.arc(box, -90, -90 + 360 * min(progress, 1.0), fill=tuple(colour), width=max(int(0.09 * ph), 3))
    child(d, cx + 0.09 * ph * dance, cy + 0.3 * ph, 0.62 * ph, wave=dance if not frozen else 0.0, arms_up=False)
    if not frozen:  # motion marks beside the dancing child
        for sx in (-1, 1):
            x0 = cx + sx * 0.28 * ph
            for k in range(2):
                y0 = cy - 0.12 * ph + k * 0.16 * ph
                d.arc((x0 - 0.06 * ph, y0, x0 + 0.06 * ph, y0 + 0.12 * ph), 90 - sx * 90 - 60, 90 - sx * 90 + 60,
                      fill=INK, width=max(int(0.02 * ph), 1))
    if text:
        d.text((1.55 * ph, 0.5 * ph), text, font=font(0.3 * ph), fill=INK, anchor="mm")
    return img.resize((pw // SUPER, ph // SUPER), Image.LANCZOS)


HINT = (255, 140, 60)


def edge_hint(d: ImageDraw.ImageDraw, x: float, h: int, size: float, kind: str, phase: float) -> None:
    """A hint at the bottom edge of a frame ``h`` high, around ``x``, for a child seen badly:
    "far" — footprints and chevrons pointing down, toward the screen (come closer); "near" —
    chevrons pointing up, away (step back); "poor" — a pulsing pair of footprints (step into
    view). ``size`` pixels sets its scale; ``phase`` (0..1) animates the chevrons."""
    y = h - 0.55 * size
    pulse = 0.5 + 0.5 * math.sin(2 * math.pi * phase)
    foot = 0.45 * size * (1.0 + (0.25 * pulse if kind == "poor" else 0.0))
    footprints(d, [(x, y + 0.25 * size)], [foot], (150, 90, 60))
    if kind not in ("far", "near"):
        return
    sign = 1 if kind == "far" else -1
    lit = int(phase * 3) % 3
    for side in (-1, 1):
        cx = x + side * 0.9 * size
        for k in range(3):
            cy = y - 0.55 * size + k * 0.32 * size if sign > 0 else y + 0.2 * size - k * 0.32 * size
            c = HINT if k == lit else tuple(int(0.5 * v + 0.5 * 255) for v in HINT)
            tip = cy + sign * 0.22 * size
            d.line([(cx - 0.3 * size, cy), (cx, tip), (cx + 0.3 * size, cy)], fill=c,
                   width=max(int(0.12 * size), 2), joint="curve")


def figure(d: ImageDraw.ImageDraw, points: np.ndarray, parents, colour, head: int | None, width: float) -> None:
    """A performer's stick figure: ``points`` (J, 2) pixels (NaN rows not drawn), bones to
    ``parents``, a round head at joint ``head``."""
    for j, p in enumerate(parents):
        if p >= 0 and np.all(np.isfinite(points[[j, p]])):
            _line(d, points[p], points[j], tuple(colour), width)
    if head is not None and np.all(np.isfinite(points[head])):
        r = 2.2 * width
        hx, hy = points[head]
        d.ellipse((hx - r, hy - r, hx + r, hy + r), fill=tuple(colour))


def _zees(d: ImageDraw.ImageDraw, x: float, y: float, size: float, phase: float, colour) -> None:
    """"Z z z" rising to the upper right, drawn as strokes (no font needed)."""
    for k in range(3):
        s = size * (0.6 + 0.25 * k)
        off = (phase + k / 3.0) % 1.0
        zx, zy = x + k * size * 0.9, y - k * size * 1.0 - off * size * 0.4
        pts = [(zx, zy), (zx + s, zy), (zx, zy + s), (zx + s, zy + s)]
        d.line(pts, fill=colour, width=max(int(s * 0.16), 2), joint="curve")


def _sleeping_creature(d: ImageDraw.ImageDraw, x: float, y: float, s: float) -> None:
    """A dozing blob with its tentacles curled under it, eyes shut."""
    shade = tuple(int(c * 0.85) for c in CREATURE)
    for k in range(7):
        tx = x - 0.42 * s + k * 0.14 * s
        d.ellipse((tx - 0.07 * s, y - 0.1 * s, tx + 0.09 * s, y + 0.06 * s), fill=shade)
    d.chord((x - 0.5 * s, y - 0.85 * s, x + 0.5 * s, y + 0.15 * s), 180, 360, fill=CREATURE)
    d.rectangle((x - 0.5 * s, y - 0.36 * s, x + 0.5 * s, y - 0.05 * s), fill=CREATURE)
    for sx in (-1, 1):
        ex = x + sx * 0.17 * s
        d.arc((ex - 0.08 * s, y - 0.42 * s, ex + 0.08 * s, y - 0.3 * s), 0, 180, fill=INK, width=max(int(0.025 * s), 2))
    d.arc((x - 0.06 * s, y - 0.27 * s, x + 0.06 * s, y - 0.17 * s), 20, 160, fill=INK, width=max(int(0.02 * s), 1))


def nap_picture(w: int, h: int, phase: float, text: str = "Taking a nap... back soon!") -> Image.Image:
    """Full screen: a creature asleep under the moon and stars."""
    W, H = w * SUPER, h * SUPER
    img = gradient(W, H, NIGHT_TOP, NIGHT_BOTTOM)
    d = ImageDraw.Draw(img)
    rng = np.random.default_rng(7)
    for _ in range(60):
        sx, sy = rng.uniform(0, W), rng.uniform(0, 0.6 * H)
        r = rng.uniform(0.002, 0.006) * H * (0.7 + 0.3 * math.sin(6.283 * phase + sx))
        d.ellipse((sx - r, sy - r, sx + r, sy + r), fill=(255, 255, 240))
    mx, my, mr = 0.8 * W, 0.2 * H, 0.1 * H
    d.ellipse((mx - mr, my - mr, mx + mr, my + mr), fill=MOON)
    d.ellipse((mx - mr * 0.45, my - mr * 1.1, mx + mr * 1.4, my + mr * 0.75), fill=NIGHT_TOP)
    _sleeping_creature(d, 0.45 * W, 0.78 * H, 0.42 * H)
    _zees(d, 0.6 * W, 0.5 * H, 0.07 * H, phase, (230, 236, 255))
    if text:
        f = font(0.07 * H)
        d.text((0.4 * W, 0.12 * H), text, font=f, fill=(230, 236, 255), anchor="mm")
    return img.resize((w, h), Image.LANCZOS)


def closer_picture(w: int, h: int, phase: float, text: str = "Come closer!") -> Image.Image:
    """Full screen: a child and footprints that walk toward the screen."""
    W, H = w * SUPER, h * SUPER
    img = gradient(W, H, DAY_TOP, DAY_BOTTOM)
    d = ImageDraw.Draw(img)
    steps = [(0.5 * W + (0.03 if k % 2 else -0.03) * W, (0.55 + 0.1 * k) * H) for k in range(4)]
    sizes = [0.035 * H * (1 + 0.35 * k) for k in range(4)]
    footprints(d, steps, sizes, (150, 90, 60), lit=int(phase * 4) % 4)
    child(d, 0.5 * W, 0.5 * H, 0.36 * H, wave=math.sin(6.283 * phase))
    for k in range(2):  # chevrons pointing down, toward the child's own side of the screen
        cy = (0.58 + 0.12 * k) * H
        cx = 0.27 * W
        for side in (cx, W - cx):
            d.line([(side - 0.05 * H, cy), (side, cy + 0.04 * H), (side + 0.05 * H, cy)], fill=(255, 140, 60),
                   width=int(0.018 * H), joint="curve")
    if text:
        d.text((0.5 * W, 0.1 * H), text, font=font(0.08 * H), fill=INK, anchor="mm")
    return img.resize((w, h), Image.LANCZOS)


def invitation(w: int, h: int, phase: float, text: str = "Come and play!") -> Image.Image:
    """The attract-mode invitation (RGBA, about a third of the frame wide): a child waving,
    footprints toward the creatures, a short line."""
    pw, ph = int(0.42 * w) * SUPER, int(0.22 * h) * SUPER
    img = Image.new("RGBA", (pw, ph), (0, 0, 0, 0))
    d = ImageDraw.Draw(img)
    d.rounded_rectangle((0, 0, pw - 1, ph - 1), radius=int(0.2 * ph), fill=PANEL + (225,))
    child(d, 0.16 * pw, 0.9 * ph, 0.8 * ph, wave=math.sin(6.283 * phase))
    steps = [(0.33 * pw + k * 0.07 * pw, 0.8 * ph - k * 0.08 * ph) for k in range(3)]
    footprints(d, steps, [0.09 * ph] * 3, (255, 140, 60), lit=int(phase * 3) % 3)
    if text:
        d.text((0.72 * pw, 0.5 * ph), text, font=font(0.2 * ph), fill=INK, anchor="mm")
    return img.resize((pw // SUPER, ph // SUPER), Image.LANCZOS)


class Pictures:
    """Caches of the pictures per frame size and animation phase (``steps`` per cycle), so a
    frame costs a paste, not a drawing."""

    def __init__(self, width: int, height: int, steps: int = 12) -> None:
        self.w, self.h, self.steps = int(width), int(height), int(steps)
        self._cache: dict = {}

    def get(self, name: str, t: float, text: str) -> Image.Image:
        k = int(t * self.steps / 2.0) % self.steps  # a cycle lasts 2 s
        key = (name, k, text)
        img = self._cache.get(key)
        if img is None:
            make = {"nap": nap_picture, "come_closer": closer_picture, "invitation": invitation}[name]
            img = make(self.w, self.h, k / self.steps, text)
            if len(self._cache) > 4 * self.steps:
                self._cache.clear()
            self._cache[key] = img
        return img
