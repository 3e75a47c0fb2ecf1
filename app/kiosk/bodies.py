"""What the kiosk reads from a tracked body: its parts, whether it stands still, its gestures.

A :class:`BodyMap` finds, by joint names, the body parts of a device's topology (``arms``,
``legs``, ``upper_body``, ``hands``, ``all``: the source joints each one gives the matching,
root first), and the joints the gestures watch (head, hands, pelvis). Kinect v1 (OSCeleton, NI
mate), Kinect v2, Azure Kinect, Unity humanoids (VMC) and the Leap's two hands are known; any
other skeleton offers ``all``.

Positions here are metres in the device's axes (a frame's positions times ``topology.units``);
a Kinect looks along +Z, so z is the distance from the sensor and x runs sideways.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

CONFIDENT = 0.5          # a joint counts as tracked at this confidence
TRACKED_SHARE = 0.6      # a body is tracked well when this share of its core joints is
RAISE_MARGIN = 0.05      # hands this far above the head count as raised (metres)
LEAP_RAISE = 0.25        # a Leap palm this high above the device counts as raised (metres)
MIDDLE_SLOPE = 0.3       # |x| < this * z: the body stands in the middle of the sensor's view
GESTURE_REFRACTORY = 0.8  # seconds between two gestures
SKIP_HOLD = 0.6          # hands joined above the head this long: the skip gesture
JOINED_METRES = 0.25     # hands closer than this are joined (a Leap's palms: LEAP_JOINED)
LEAP_JOINED = 0.12
SMOOTH_SECONDS = 0.05    # stillness looks at joints smoothed over about this long (the jitter)
ROOT_RADIUS = 0.12       # a pelvis this far from where it stood is a child walking, not holding still
ROOT_SECONDS = 0.3       # where the pelvis stood follows it this slowly (a sway stays near it)

# (near, far) metres from the sensor where each device's body tracking works (its makers'
# figures, a little inside the far end where tracking turns to guessing): Kinect v1 through
# OpenNI (OSCeleton, NI mate; an Orbbec Astra through OpenNI has about the same), Kinect v2,
# Azure Kinect (narrow depth mode; an Orbbec Femto runs the same body tracking).
DEVICE_RANGES = {"osceleton": (0.8, 4.0), "nimate": (0.8, 4.0), "kinectv2-osc": (0.5, 4.5),
                 "azure-kinect": (0.5, 3.9)}
DEFAULT_RANGE = (0.5, 4.0)  # any other body device


def device_range(route: str, near: float | None = None, far: float | None = None) -> tuple[float, float]:
    """(near, far) for device route ``route`` (its name before any ':'; a simulated bridge is
    an OSCeleton): ``near``/``far`` given win, the rest is the device's own range."""
    name = route.split(":", 1)[0].removeprefix("simulated-")
    lo, hi = DEVICE_RANGES.get(name, DEFAULT_RANGE)
    return (lo if near is None else float(near)), (hi if far is None else float(far))


@dataclass(frozen=True)
class _Layout:
    """Joint names of one device family: ``probe`` tells it apart; sides are spelt ``{S}``."""

    probe: str
    sides: tuple[str, str]
    arm_root: str
    arm: tuple[str, ...]
    leg_root: str
    leg: tuple[str, ...]
    neck: tuple[str, ...]
    head: str
    hand: str


_LAYOUTS = (
    _Layout("ShoulderCenter", ("Left", "Right"), "ShoulderCenter", ("Shoulder{S}", "Elbow{S}", "Wrist{S}", "Hand{S}"),
            "HipCenter", ("Hip{S}", "Knee{S}", "Ankle{S}", "Foot{S}"), ("Head",), "Head", "Hand{S}"),
    _Layout("SpineShoulder", ("Left", "Right"), "SpineShoulder", ("Shoulder{S}", "Elbow{S}", "Wrist{S}", "Hand{S}"),
            "SpineBase", ("Hip{S}", "Knee{S}", "Ankle{S}", "Foot{S}"), ("Neck", "Head"), "Head", "Hand{S}"),
    _Layout("SPINE_CHEST", ("LEFT", "RIGHT"), "SPINE_CHEST",
            ("CLAVICLE_{S}", "SHOULDER_{S}", "ELBOW_{S}", "WRIST_{S}", "HAND_{S}"),
            "PELVIS", ("HIP_{S}", "KNEE_{S}", "ANKLE_{S}", "FOOT_{S}"), ("NECK", "HEAD"), "HEAD", "HAND_{S}"),
    _Layout("UpperChest", ("Left", "Right"), "UpperChest",
            ("{S}Shoulder", "{S}UpperArm", "{S}LowerArm", "{S}Hand"),
            "Hips", ("{S}UpperLeg", "{S}LowerLeg", "{S}Foot"), ("Neck", "Head"), "Head", "{S}Hand"),
)
_LEAP_HAND = ("palm", "thumb_mcp", "thumb_pip", "thumb_dip", "thumb_tip", "index_mcp", "index_pip", "index_dip",
              "index_tip", "pinky_mcp", "pinky_pip", "pinky_dip", "pinky_tip")


@dataclass
class BodyMap:
    """The body parts of one topology. ``parts``: part → source joint names (root first);
    ``head``, ``hands`` (left, right), ``root``: joint indices (None where the device has none);
    ``core``: joints whose tracking says whether the body is seen well; ``units``: metres per
    source unit; ``leap``: the two hands of a Leap (gestures read the palms)."""

    names: list[str]
    parts: dict[str, list[str]]
    head: int | None = None
    hands: tuple[int, int] | None = None
    root: int | None = None
    core: list[int] = field(default_factory=list)
    units: float = 1.0
    leap: bool = False

    def part_joints(self, part: str) -> list[int]:
        index = {n: i for i, n in enumerate(self.names)}
        return [index[n] for n in self.parts.get(part, [])]


def body_map(topology) -> BodyMap:
    """The BodyMap of a device topology (``devices.source.Topology``)."""
    sk = topology.skeleton
    names = list(sk.names)
    have = set(names)
    index = {n: i for i, n in enumerate(names)}
    units = float(topology.units)
    for lay in _LAYOUTS:
        if lay.probe not in have:
            continue
        def side(tpl):
            return [t.replace("{S}", s) for s in lay.sides for t in tpl]
        arms = [lay.arm_root] + side(lay.arm)
        legs = [lay.leg_root] + side(lay.leg)
        parts = {"arms": arms, "legs": legs, "upper_body": [lay.arm_root, *lay.neck] + side(lay.arm), "all": names}
        parts = {k: v for k, v in parts.items() if set(v) <= have}
        hands = tuple(index[lay.hand.replace("{S}", s)] for s in lay.sides)
        core = sorted({index[n] for n in (lay.head, lay.arm_root, lay.leg_root, *side(lay.arm), *side(lay.leg)[:2])
                       if n in index})
        return BodyMap(names, parts, index.get(lay.head), hands, index.get(lay.leg_root), core, units)
    if "left_palm" in have and "right_palm" in have:
        parts = {"hands": [f"right_{n}" for n in _LEAP_HAND], "all": names}
        hands = (index["left_palm"], index["right_palm"])
        return BodyMap(names, parts, None, hands, None, list(hands), units, leap=True)
    return BodyMap(names, {"all": names}, None, None, None, list(range(len(names))), units)


def metres(bmap: BodyMap, frame) -> tuple[np.ndarray, np.ndarray]:
    """(positions (J, 3) metres, confidence (J,)) of a positions frame; confidence 1 where the
    frame has none."""
    pos = np.asarray(frame.positions, np.float64) * bmap.units
    conf = (np.ones(len(pos), np.float32) if frame.confidence is None
            else np.asarray(frame.confidence, np.float32))
    return pos, conf


def tracking(bmap: BodyMap, pos: np.ndarray, conf: np.ndarray, far: float, near: float = 0.0) -> str:
    """How well a body is seen: "" (well), "far" (further than ``far`` metres), "near" (closer
    than ``near``) or "poor" (too few of its core joints tracked, or not-a-number positions)."""
    core = bmap.core
    ok = (conf[core] >= CONFIDENT) & np.all(np.isfinite(pos[core]), axis=1)
    if bmap.leap:
        return "" if ok.any() else "poor"
    if ok.mean() < TRACKED_SHARE:
        return "poor"
    if bmap.root is not None and np.isfinite(pos[bmap.root, 2]) and pos[bmap.root, 2] > far:
        return "far"
    if bmap.root is not None and np.isfinite(pos[bmap.root, 2]) and 0 < pos[bmap.root, 2] < near:
        return "near"
    return ""


def in_middle(bmap: BodyMap, pos: np.ndarray, conf: np.ndarray) -> bool:
    """True when the body stands in the middle of the view, where a child does not simply
    walk out of it (a bridge that goes silent then has most likely stopped)."""
    if bmap.leap:
        palms = [j for j in bmap.hands if conf[j] >= CONFIDENT]
        return bool(palms) and all(abs(pos[j, 0]) < 0.15 for j in palms)
    if bmap.root is None or conf[bmap.root] < CONFIDENT:
        return False
    x, z = pos[bmap.root, 0], pos[bmap.root, 2]
    return bool(np.isfinite(x) and np.isfinite(z) and z > 0 and abs(x) < MIDDLE_SLOPE * z)


def middle_shown(bmap: BodyMap, conf: np.ndarray) -> bool:
    """Whether a frame shows what :func:`in_middle` reads (a partial frame, the last a bridge
    sent before it died, may lack the body's root: it says nothing about where the child stood)."""
    if bmap.leap:
        return True
    return bmap.root is not None and conf[bmap.root] >= CONFIDENT


def hands_raised(bmap: BodyMap, pos: np.ndarray, conf: np.ndarray) -> bool:
    """Both hands above the head (a Leap: both palms in view, high above the device)."""
    if bmap.hands is None:
        return False
    hl, hr = bmap.hands
    if conf[hl] < CONFIDENT or conf[hr] < CONFIDENT:
        return False
    if bmap.leap:
        return bool(pos[hl, 1] > LEAP_RAISE and pos[hr, 1] > LEAP_RAISE)
    if bmap.head is None or conf[bmap.head] < CONFIDENT:
        return False
    top = pos[bmap.head, 1] + RAISE_MARGIN
    return bool(pos[hl, 1] > top and pos[hr, 1] > top)


def hands_joined_above(bmap: BodyMap, pos: np.ndarray, conf: np.ndarray) -> bool:
    """Both hands above the head and together (palms joined over it, a "rocket"): a pose no
    part of a creature asks for, unlike arms held up apart."""
    if not hands_raised(bmap, pos, conf):
        return False
    hl, hr = bmap.hands
    apart = float(np.linalg.norm(pos[hl] - pos[hr]))
    return bool(np.isfinite(apart) and apart < (LEAP_JOINED if bmap.leap else JOINED_METRES))


class Gesture:
    """The cycle gesture, one event per gesture: ``update(t, pos, conf)`` is True at the frame
    the gesture happens.

    ``raise_both_hands``: both hands joined above the head and held there SKIP_HOLD seconds
    (the event comes then, once per raise); a pump of the arms, or arms held up apart (a pose
    that picks a part), is no gesture. ``step_sideways``: the pelvis has moved ``step`` metres
    sideways from where it stood at the last event. At most one event per GESTURE_REFRACTORY
    seconds. ``busy`` is True while the hands are joined above the head and the event has not
    come yet: a dwell must not complete then."""

    def __init__(self, bmap: BodyMap, kind: str, step: float = 0.35) -> None:
        self.bmap, self.kind, self.step = bmap, kind, float(step)
        self.busy = False
        self._up_since: float | None = None
        self._fired_this_raise = False
        self._anchor: float | None = None
        self._last = -np.inf

    def reset(self) -> None:
        self.busy = False
        self._up_since = None
        self._anchor = None

    def update(self, t: float, pos: np.ndarray, conf: np.ndarray) -> bool:
        fired = False
        if self.kind == "raise_both_hands":
            up = hands_joined_above(self.bmap, pos, conf)
            if not up:
                self._up_since, self._fired_this_raise = None, False
            elif self._up_since is None:
                self._up_since = t
            if up and not self._fired_this_raise and t - self._up_since >= SKIP_HOLD:
                fired = t - self._last >= GESTURE_REFRACTORY
                self._fired_this_raise = True
            self.busy = up and not self._fired_this_raise
        elif self.kind == "step_sideways":
            r = self.bmap.root
            if r is None or conf[r] < CONFIDENT or not np.isfinite(pos[r, 0]):
                return False
            x = float(pos[r, 0])
            if self._anchor is None:
                self._anchor = x
            fired = abs(x - self._anchor) >= self.step and t - self._last >= GESTURE_REFRACTORY
            if fired:
                self._anchor = x
        if fired:
            self._last = t
        return bool(fired)


class Stillness:
    """How long body joints have been held still: ``update(t, pos, which)`` → seconds.

    A child never stands like a statue: the whole body sways, held-out arms wobble by a few
    centimetres, the sensor jitters. So the joints are taken relative to ``root`` (the pelvis:
    a sway of the whole body is no move of a part), lightly smoothed (SMOOTH_SECONDS), and kept
    for the last ``horizon`` seconds. A joint is still since the oldest of its samples from
    which on every sample lies within ``radius`` of the middle of those samples (half the
    diagonal of their bounding box): a sway about a pose stays inside, a move of the part does
    not, and the count starts at the frame the joint came to rest, not a few tenths later.
    The answer is how long all of ``which`` (a subset of ``joints``: the ones the highlighted
    part binds; None: all) have been still, at most ``horizon``, so a joint the part does not
    bind may move, and highlighting another part on joints that held still goes on counting.
    A pelvis that walks (ROOT_RADIUS from where it stood, which follows it over about
    ROOT_SECONDS: faster than about ROOT_RADIUS / ROOT_SECONDS) starts every joint again;
    ``root_still`` is how long it has stood."""

    def __init__(self, joints: list[int], radius: float, root: int | None = None, horizon: float = 4.0) -> None:
        self.joints = list(joints)
        self.radius = float(radius)
        self.root = root
        self.horizon = float(horizon)
        self._slot = {j: k for k, j in enumerate(self.joints)}
        self.reset()

    def reset(self) -> None:
        self._times: list[float] = []            # the kept samples' times ...
        self._samples: list[np.ndarray] = []     # ... and their (J, 3) joints, smoothed, from the pelvis
        self._smooth: np.ndarray | None = None
        self._t: float | None = None
        self._where: np.ndarray | None = None   # where the pelvis stands (follows it)
        self._root_since: float | None = None   # when it stopped walking
        self.root_still = 0.0

    def update(self, t: float, pos: np.ndarray, which=None) -> float:
        p = pos[self.joints]
        here = pos[self.root] if self.root is not None else None
        if here is not None:
            p = p - here
        if not np.all(np.isfinite(p)) or (here is not None and not np.all(np.isfinite(here))):
            self.reset()
            return 0.0
        dt = 0.0 if self._t is None else max(t - self._t, 0.0)
        if self._smooth is None:
            self._smooth = p.copy()
            self._root_since = t
            self._where = None if here is None else here.copy()
        else:
            self._smooth = self._smooth + (1.0 - np.exp(-dt / SMOOTH_SECONDS)) * (p - self._smooth)
            if here is not None:
                self._where += (1.0 - np.exp(-dt / ROOT_SECONDS)) * (here - self._where)
                if float(np.linalg.norm(here - self._where)) > ROOT_RADIUS:
                    self._root_since = t  # walking: nothing the body did until now counts
        self._t = t
        self._times.append(t)
        self._samples.append(self._smooth.copy())
        while self._times[0] < t - self.horizon or self._times[0] < self._root_since:
            del self._times[0], self._samples[0]
        self.root_still = t - self._root_since
        # Newest first: the bounding box of the newest k samples of each joint, for every k.
        back = np.stack(self._samples[::-1])                       # (K, J, 3)
        spread = np.maximum.accumulate(back, axis=0) - np.minimum.accumulate(back, axis=0)
        out = 0.5 * np.linalg.norm(spread, axis=2) > self.radius   # (K, J): sample k is outside
        idx = [self._slot[j] for j in which if j in self._slot] if which is not None else None
        if idx:
            out = out[:, idx]
        # The newest sample outside any joint's box: stillness began at the sample after it.
        bad = np.nonzero(out.any(axis=1))[0]
        first = bad[0] - 1 if len(bad) else len(back) - 1
        return float(t - self._times[::-1][first])
