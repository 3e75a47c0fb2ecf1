"""What the numbers of a Kinect bridge mean: metres, centimetres, millimetres or OSCeleton's
normalised 0–1 range, given or worked out from the first frames that show a body.

Bridges send joint positions in camera space but not in one unit: OSCeleton's raw real-world
modes and Orbbec bridges send millimetres, Zillode's OSCeleton-KinectSDK centimetres (some of
its builds millimetres), KinectV2-OSC and most forks metres, and OSCeleton's default output is
normalised. Normalised values are OSCeleton's mapping of real-world millimetres ``(X, Y, Z)``::

    x = (1280 - X) / 2560        y = (960 - Y) / 1920        z = Z * 7.8125 / 10000

so x grows to the performer's left (mirrored), y grows downwards and z is the depth divided by
1.28 m (0 to about 7.8). :func:`to_metres` inverts it exactly: ``X = 1.28 - 2.56 x``,
``Y = 0.96 - 1.92 y``, ``Z = 1.28 z`` metres. (The oldest OSCeleton builds divided Y by 2560
like X; read with this mapping their bodies come out 25 % shorter, same directions.)

Detection (:func:`detect`) reads one frame that has a head or neck and a torso or hip joint,
and keeps the units under which that body is one a Kinect can see: depth (median z) 0.3–10 m,
every coordinate within 6 m, the body's largest extent 0.25–3 m, and the head above the torso
(y up). Metres and normalised differ in the last test (normalised y grows downwards); when
several units fit, the one whose extent is nearest a person's (1.2 m) wins. A frame that is no
whole upright body under any unit is read by its depth alone (m, cm, mm, normalised in that
order); a frame out of view under every unit fits none, and the reason says what was seen.
"""
from __future__ import annotations

import math

import numpy as np

UNITS = ("m", "cm", "mm", "normalised")
AUTO = "auto"
_ALIASES = {"m": "m", "metres": "m", "meters": "m", "cm": "cm", "centimetres": "cm", "centimeters": "cm",
            "mm": "mm", "millimetres": "mm", "millimeters": "mm", "normalised": "normalised",
            "normalized": "normalised", "norm": "normalised", "auto": AUTO}
_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}
# OSCeleton's normalised mode, inverted: metres = offset + scale * value, per axis.
NORMALISED_SCALE = np.array([-2.56, -1.92, 1.28])
NORMALISED_OFFSET = np.array([1.28, 0.96, 0.0])

DEPTH_M = (0.3, 10.0)     # a Kinect-class sensor sees bodies this far away
REACH_M = 6.0             # no coordinate of a body it sees is further out than this
EXTENT_M = (0.25, 3.0)    # a body's largest extent (a child's upper half up to arms spread high)
UPRIGHT_M = 0.05          # the head (or neck) is at least this far above the torso (or hips)
TYPICAL_EXTENT_M = 1.2


def parse_units(text) -> str:
    """``"mm"``, ``"metres"``, ``"normalized"``… → one of :data:`UNITS` or ``"auto"``;
    ValueError naming the choices otherwise."""
    key = str(text).strip().lower()
    if key not in _ALIASES:
        raise ValueError(f"units {str(text)[:40]!r}: expected one of {', '.join(UNITS)} or auto")
    return _ALIASES[key]


def to_metres(unit: str, xyz: np.ndarray) -> np.ndarray:
    """xyz : (..., 3) float64 in ``unit`` → (..., 3) float64 metres, camera space, +Y up."""
    xyz = np.asarray(xyz, dtype=np.float64)
    if unit == "normalised":
        return NORMALISED_OFFSET + NORMALISED_SCALE * xyz
    return xyz * _SCALE[unit]


def _check(unit: str, raw: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> tuple[bool, bool, float, float, str]:
    """(seen: the depth and reach fit, body: the extent and uprightness fit too, extent m,
    head height above the torso m, why not)."""
    m = to_metres(unit, raw)
    depth = float(np.median(m[:, 2]))
    extent = float(np.max(np.ptp(m, axis=0)))
    up = float(np.mean(to_metres(unit, upper)[:, 1]) - np.mean(to_metres(unit, lower)[:, 1]))
    if not DEPTH_M[0] <= depth <= DEPTH_M[1]:
        return False, False, extent, up, f"depth {depth:.3g} m"
    if float(np.max(np.abs(m))) > REACH_M:
        return False, False, extent, up, f"a joint {float(np.max(np.abs(m))):.3g} m out"
    if not EXTENT_M[0] <= extent <= EXTENT_M[1]:
        return True, False, extent, up, f"a body {extent:.3g} m across"
    if up < UPRIGHT_M:
        return True, False, extent, up, "the head not above the torso"
    return True, True, extent, up, ""


def fits(unit: str, raw: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> bool:
    """Whether one frame (as for :func:`detect`) is in view of a Kinect when read in ``unit``."""
    return _check(unit, raw, upper, lower)[0]


def whole(unit: str, raw: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> bool:
    """Whether one frame read in ``unit`` is a whole upright body in view."""
    return _check(unit, raw, upper, lower)[1]


def detect(raw: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> tuple[str | None, str]:
    """The units of one frame's joints as the bridge sent them.

    raw : (N, 3) float64 the frame's finite joint values, N >= 4; upper : (U, 3) those of the
    head and neck, lower : (L, 3) those of the torso and hips (U, L >= 1).
    Returns (unit, how) or (None, why no unit fits, for a technician). A unit under which the
    frame is a whole upright body wins (the extent nearest a person's among several); when none
    is, the units under which it is at least in view (depth and reach) are taken in the order
    m, cm, mm, normalised, except that normalised wins over metres when its head is the one above."""
    body, seen, why = [], [], []
    for unit in UNITS:
        in_view, whole, extent, up, reason = _check(unit, raw, upper, lower)
        if whole:
            body.append((abs(math.log(extent / TYPICAL_EXTENT_M)), unit))
        elif in_view:
            seen.append((unit, up))
        if reason:
            why.append(f"as {unit}: {reason}")
    if body:
        return min(body)[1], "a whole upright body"
    if seen:
        ups = dict(seen)
        if "m" in ups and "normalised" in ups and ups["normalised"] > ups["m"]:
            return "normalised", "the depth (the body did not look whole and upright)"
        return seen[0][0], "the depth (the body did not look whole and upright)"
    z = np.median(raw[:, 2])
    span = float(np.max(np.ptp(raw, axis=0)))
    return None, (f"the bridge's values fit no unit (median depth {z:.4g}, body {span:.4g} across in its "
                  f"numbers; {'; '.join(why)})")


def describe(unit: str) -> str:
    """One phrase for a status line: "millimetres", "normalised 0-1 (OSCeleton)"."""
    return {"m": "metres", "cm": "centimetres", "mm": "millimetres",
            "normalised": "normalised 0-1 (OSCeleton)"}.get(unit, unit)
