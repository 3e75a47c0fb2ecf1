"""Which performer colours show on which creature. A part being chosen is tinted by blending
the performer's colour into the creature's own (:data:`CHOOSING_TINT` at the faintest moment of
its pulse); a colour that blends into a shade of the creature (green into the red squid reads
as olive) says nothing. Each colour is judged by the contrast ratio (WCAG 2's formula on
relative luminance) between that faintest blend and the creature's material colour.
"""
from __future__ import annotations

import numpy as np

CHOOSING_TINT = (0.65, 0.85)  # the tint's strength while choosing pulses between these
CHOSEN_TINT = 0.8             # and once the part is taken
MIN_CONTRAST = 1.3            # the faintest blend must differ this much from the creature


def _linear(rgb) -> np.ndarray:
    c = np.asarray(rgb, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def luminance(rgb) -> float:
    """Relative luminance of an sRGB colour (components 0..1)."""
    r, g, b = _linear(rgb)
    return float(0.2126 * r + 0.7152 * g + 0.0722 * b)


def contrast_ratio(a, b) -> float:
    """WCAG contrast ratio of two sRGB colours (0..1): 1 (the same) to 21 (black on white)."""
    la, lb = sorted((luminance(a), luminance(b)))
    return (lb + 0.05) / (la + 0.05)


def material_colour(character, default=(0.78, 0.74, 0.70)) -> np.ndarray:
    """(3,) float64: the creature's colour, the mean of its vertex colours (``default`` when
    it has none)."""
    skin = getattr(character, "skin", None)
    cols = getattr(skin, "colors", None) if skin is not None else None
    if cols is None or not np.size(cols):
        return np.asarray(default, np.float64)
    return np.asarray(cols, np.float64).reshape(-1, 3).mean(axis=0)


def tint_contrast(colour_255, material) -> float:
    """The contrast ratio between ``material`` (0..1) and ``colour_255`` (r, g, b 0..255)
    blended into it at the faintest choosing tint."""
    w = CHOOSING_TINT[0]
    c = np.asarray(colour_255, np.float64) / 255.0
    return contrast_ratio(np.asarray(material) * (1 - w) + c * w, material)


def pick_colour(colours, used, material) -> tuple:
    """The first of ``colours`` (config order) not in ``used`` whose blend shows on
    ``material`` (contrast >= MIN_CONTRAST); when none does, the free one that shows best."""
    free = [c for c in colours if c not in used]
    good = [c for c in free if tint_contrast(c, material) >= MIN_CONTRAST]
    return good[0] if good else max(free, key=lambda c: tint_contrast(c, material))
