"""Simulated visitors: children who walk up to a Kinect, pose, hold still, play and leave, as an
OSCeleton bridge would report them — for the soak benchmark, the tests and trying a kiosk
without a sensor (``animesh kiosk --simulate SEED``).

A :class:`Visitor` is a choreography of :class:`Move` segments on the kiosk's timeline; its
:meth:`Visitor.joints` gives the 15 OpenNI joints OSCeleton sends (metres, Kinect camera space:
the sensor looks along +Z, +Y up, the child faces the sensor, their right hand toward +X).
:func:`plan_visits` draws a day of visits from a seed: gaps of attract mode, one or two children
at once, poses that pick a part, the cycle gesture, occlusion dropouts, NaN floods, and the
bridge stopping and starting again.

:class:`SimulatedBridge` is an :class:`devices.osc_kinect.OscKinectBridge` fed those frames as
OSC datagrams on a simulated clock — the bridge's own decoder, no socket — so hours of visitors
run in minutes and every layer above the socket is the one a real installation runs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from animesh.devices import oscwire
from animesh.devices.osc_kinect import OscKinectBridge

FRAME_RATE = 30.0
OPENNI_JOINTS = ("head", "neck", "torso", "l_shoulder", "l_elbow", "l_hand", "r_shoulder", "r_elbow", "r_hand",
                 "l_hip", "l_knee", "l_foot", "r_hip", "r_knee", "r_foot")
# Named poses: (left arm, right arm) elevation in degrees from hanging down.
POSES = {"down": (10.0, 10.0), "wide": (90.0, 90.0), "up": (165.0, 165.0), "left_up": (165.0, 10.0)}


@dataclass
class Move:
    """One segment of a choreography: ``kind`` and how long it lasts (seconds).

    kinds: ``enter`` (walk in from the side named by ``side`` to ``x``), ``hold`` (arms at
    ``pose``, still), ``raise`` (palms joined above the head), ``step`` (``dx`` metres sideways, ``dz`` back),
    ``play`` (arms swinging around ``pose``), ``leave`` (walk out to the side), ``occlude``
    (as ``play`` but ``hidden`` joints are not sent), ``nan`` (every coordinate NaN)."""

    kind: str
    seconds: float
    pose: str = "down"
    dx: float = 0.0
    hidden: tuple = ()
    dz: float = 0.0  # with ``step``: metres away from the sensor (negative: toward it)


@dataclass
class Visitor:
    """One child: the bridge's user id, when they arrive, where they stand (x, z metres), how
    tall, and what they do. ``goodbye``: the bridge says /lost_user when they have left."""

    user: int
    arrive: float
    moves: list[Move]
    x: float = 0.0
    z: float = 2.2
    height: float = 1.25
    side: float = 1.0
    goodbye: bool = True
    seed: int = 0
    sway: float = 0.0  # metres: how far held-out hands wobble (the body sways half that); 0: a statue
    _starts: list = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        t = self.arrive
        self._starts = []
        for m in self.moves:
            self._starts.append(t)
            t += m.seconds
        self.leave = t

    def move_at(self, t: float) -> tuple[Move, float, float] | None:
        """(move, seconds into it, its fraction done) at time ``t``, None outside the visit."""
        if not self.arrive <= t < self.leave:
            return None
        for m, s in zip(reversed(self.moves), reversed(self._starts)):
            if t >= s:
                return m, t - s, (t - s) / max(m.seconds, 1e-9)
        return None

    def _x_at(self, t: float) -> float:
        """Where the child stands sideways at ``t``: steps add up, entering and leaving walk."""
        x = self.x
        for m, s in zip(self.moves, self._starts):
            if m.kind == "step":
                x += m.dx * float(np.clip((t - s) / max(m.seconds, 1e-9), 0.0, 1.0))
        m, into, frac = self.move_at(t) or (None, 0.0, 0.0)
        edge = self.side * 1.8
        if m is not None and m.kind == "enter":
            return edge + (x - edge) * _ease(frac)
        if m is not None and m.kind == "leave":
            return x + (edge - x) * _ease(frac)
        return x

    def _z_at(self, t: float) -> float:
        """How far from the sensor the child stands at ``t`` (steps back and forth add up)."""
        z = self.z
        for m, s in zip(self.moves, self._starts):
            if m.kind == "step" and m.dz:
                z += m.dz * float(np.clip((t - s) / max(m.seconds, 1e-9), 0.0, 1.0))
        return z

    def joints(self, t: float) -> dict[str, tuple[float, float, float]] | None:
        """The OpenNI joints OSCeleton would send at ``t`` (metres), NaN coordinates during a
        ``nan`` move; hidden joints left out; None while the child is not there."""
        at = self.move_at(t)
        if at is None:
            return None
        m, into, frac = at
        h = self.height
        x = self._x_at(t)
        rng = np.random.default_rng((self.seed * 1_000_003 + int(round(t * FRAME_RATE))) & 0x7FFFFFFF)
        la, ra = POSES.get(m.pose, POSES["down"])
        walking = m.kind in ("enter", "leave")
        if m.kind == "raise":
            la = ra = 170.0
        elif m.kind in ("play", "occlude"):
            ph = 2 * math.pi * 0.6 * into
            la += 35.0 * math.sin(ph)
            ra += 35.0 * math.sin(ph + 1.3)
        elif walking:
            la, ra = 15.0 + 10.0 * math.sin(6 * into), 15.0 - 10.0 * math.sin(6 * into)
        hip = np.array([x, -1.0 + 0.53 * h, self._z_at(t)])   # the sensor stands 1 m above the floor
        neck = hip + [0.0, 0.29 * h, 0.0]
        out = {"torso": tuple(hip + [0.0, 0.14 * h, 0.0]), "neck": tuple(neck),
               "head": tuple(neck + [0.0, 0.11 * h, 0.0])}
        for side, sx, angle in (("l", -1.0, la), ("r", 1.0, ra)):
            a = math.radians(angle)
            d = np.array([math.sin(a) * sx, -math.cos(a), 0.0])
            sh = neck + [0.11 * h * sx, -0.02 * h, 0.0]
            out[f"{side}_shoulder"], out[f"{side}_elbow"], out[f"{side}_hand"] = (
                tuple(sh), tuple(sh + 0.17 * h * d), tuple(sh + 0.36 * h * d))
            swing = 0.25 * math.sin(6 * into + (0 if sx < 0 else math.pi)) if walking else 0.0
            dl = np.array([0.04 * sx + 0.0 * swing, -1.0, swing])
            dl /= np.linalg.norm(dl)
            hp = hip + [0.055 * h * sx, -0.02 * h, 0.0]
            out[f"{side}_hip"], out[f"{side}_knee"], out[f"{side}_foot"] = (
                tuple(hp), tuple(hp + 0.24 * h * dl), tuple(hp + 0.48 * h * dl))
        if m.kind == "raise":  # palms joined above the head
            head = np.asarray(out["head"])
            for side, sx in (("l", -1.0), ("r", 1.0)):
                sh = np.asarray(out[f"{side}_shoulder"])
                out[f"{side}_elbow"] = tuple(sh + 0.17 * h * np.array([0.5 * sx, 0.866, 0.0]))
                out[f"{side}_hand"] = tuple(head + [0.04 * h * sx, 0.14 * h, 0.0])
        if self.sway > 0:
            out = self._swayed(out, t)
        if m.kind == "nan":
            return {k: (math.nan, math.nan, math.nan) for k in out}
        # A real sensor's jitter: about 4 mm.
        noise = rng.normal(0.0, 0.004, (len(out), 3))
        res = {k: tuple(float(c) for c in np.asarray(v) + n) for (k, v), n in zip(out.items(), noise)}
        for k in m.hidden:
            res.pop(k, None)
        return res


    def _swayed(self, out: dict, t: float) -> dict:
        """A child's sway: the whole body drifts by half ``sway`` (about 0.3 Hz), elbows and
        hands wobble on top of it (about 1 Hz, hands the full ``sway``), each child with phases
        of their own."""
        ph = np.random.default_rng(self.seed + 17).uniform(0, 2 * math.pi, 9)
        a = self.sway
        body = np.array([0.5 * a * math.sin(2 * math.pi * 0.31 * t + ph[0]),
                         0.1 * a * math.sin(2 * math.pi * 0.23 * t + ph[1]),
                         0.3 * a * math.sin(2 * math.pi * 0.27 * t + ph[2])])
        res = {}
        for k, v in out.items():
            extra = np.zeros(3)
            if k.endswith(("_hand", "_elbow")):
                o = 3 if k.startswith("l") else 6
                w = 0.7 * a if k.endswith("_hand") else 0.35 * a
                extra = w * np.array([math.sin(2 * math.pi * 0.9 * t + ph[o]), math.sin(2 * math.pi * 1.3 * t + ph[o + 1]),
                                      0.5 * math.sin(2 * math.pi * 0.7 * t + ph[o + 2])])
            res[k] = tuple(np.asarray(v) + body + extra)
        return res


def restless_child(seed: int, seconds: float = 600.0, sway: float = 0.05) -> list[Move]:
    """A long stream of one restless child in front of the sensor (no entering, no leaving):
    arms swinging around a pose for 1–3 s, then frozen in a pose for 1.2–3.5 s (swaying by
    ``sway``), now and then a step aside or a quick pump of the arms over the head. Cut it at
    any row (:func:`arrival_at`) for a child who walks in at that moment."""
    rng = np.random.default_rng(seed)
    poses = ("wide", "up", "down", "left_up")
    moves, t = [], 0.0
    while t < seconds:
        r = rng.random()
        pose = poses[int(rng.integers(len(poses)))]
        if r < 0.1:
            m = Move("step", 0.8, dx=float(rng.choice([-0.2, 0.2])))
        elif r < 0.2:
            m = Move("raise", 0.4)
        elif r < 0.6:
            m = Move("play", float(rng.uniform(1.0, 3.0)), pose=pose)
        else:
            m = Move("hold", float(rng.uniform(1.2, 3.5)), pose=pose)
        moves.append(m)
        t += m.seconds
    return moves


def arrival_at(moves: list[Move], row: int, arrive: float = 0.0, user: int = 1, seed: int = 0,
               sway: float = 0.05, x: float = 0.0, z: float = 2.4) -> Visitor:
    """A child who walks in (1.5 s) at ``arrive`` and goes on with ``moves`` from frame ``row``
    on (the moves before it cut off), then stays."""
    t0, cut, t = row / FRAME_RATE, [], 0.0
    for m in moves:
        if t + m.seconds > t0:
            into = max(t0 - t, 0.0)
            left = 1 - into / max(m.seconds, 1e-9)
            cut.append(Move(m.kind, m.seconds - into, pose=m.pose, dx=m.dx * left, hidden=m.hidden, dz=m.dz * left))
        t += m.seconds
    return Visitor(user, arrive, [Move("enter", 1.5), *cut], x=x, z=z, height=1.2, side=1.0 if x >= 0 else -1.0,
                   seed=seed, sway=sway)


def _ease(f: float) -> float:
    f = min(max(f, 0.0), 1.0)
    return f * f * (3 - 2 * f)


def osceleton_datagrams(visitor: Visitor, t: float, user: int | None = None) -> list[bytes]:
    """The frame of ``visitor`` at ``t`` as OSCeleton datagrams (one bundle of /joint messages:
    name, user, x, y, z, confidence); [] when the child is not there."""
    joints = visitor.joints(t)
    if joints is None:
        return []
    uid = visitor.user if user is None else user
    msgs = [oscwire.encode_message("/joint", name, uid, *[float(np.float32(c)) for c in xyz], 1.0)
            for name, xyz in joints.items()]
    return [oscwire.encode_bundle(msgs)]


@dataclass
class Outage:
    """The bridge stops sending from ``start`` for ``seconds`` (a killed bridge; it comes back
    with new user ids, as OSCeleton does after a restart)."""

    start: float
    seconds: float


@dataclass
class VisitPlan:
    """A day of visits: the visitors in order of arrival, the bridge's outages, the span."""

    visitors: list[Visitor]
    outages: list[Outage]
    seconds: float

    def outage_at(self, t: float) -> Outage | None:
        for o in self.outages:
            if o.start <= t < o.start + o.seconds:
                return o
        return None

    def epoch(self, t: float) -> int:
        """How many outages ended before ``t`` (user ids move on after each)."""
        return sum(1 for o in self.outages if o.start + o.seconds <= t)


def child_moves(rng, pose: str, cycle: bool, gesture: str, play: float, dropout: bool, nan: bool) -> list[Move]:
    """What one child does: walk in, hold a pose (which picks a part; with ``cycle``, first
    briefly, then the cycle gesture skips that part and the same pose held still picks the
    next), play, maybe an occlusion or a NaN flood, walk out."""
    moves = [Move("enter", 1.5), Move("hold", 0.6, pose="down")]
    if cycle:  # shown a part they do not want (held less than the dwell): the gesture, the same pose again
        gest = Move("raise", 1.0) if gesture == "raise_both_hands" else Move("step", 0.8, dx=0.45)
        moves += [Move("hold", 0.7, pose=pose), Move("hold", 0.4, pose="down"), gest, Move("hold", 0.4, pose="down")]
    moves.append(Move("hold", 2.6, pose=pose))
    first = play * rng.uniform(0.3, 0.7)
    moves.append(Move("play", first, pose=pose))
    if dropout:
        moves.append(Move("occlude", rng.uniform(0.3, 1.2), pose=pose,
                          hidden=("l_hand", "l_elbow", "l_knee", "l_foot")))
    if nan:
        moves.append(Move("nan", 1.6))
    moves += [Move("play", play - first, pose=pose), Move("leave", 1.5)]
    return moves


def plan_visits(seconds: float, seed: int = 0, gesture: str = "raise_both_hands", gap=(6.0, 30.0),
                play=(8.0, 40.0), pair_share: float = 0.35, outage_every: float = 1200.0) -> VisitPlan:
    """Visits over ``seconds`` of kiosk time, drawn from ``seed``: attract-mode gaps of
    ``gap`` seconds, each visit one child or (``pair_share``) two, each playing ``play``
    seconds; about one bridge outage of 15–25 s per ``outage_every`` seconds, some while a
    child stands mid-view."""
    rng = np.random.default_rng(seed)
    visitors: list[Visitor] = []
    outages: list[Outage] = []
    t = float(rng.uniform(*gap)) * 0.5
    user = 1
    poses = ("wide", "up", "down", "left_up")
    while True:
        group = 2 if rng.random() < pair_share else 1
        visit: list[Visitor] = []
        for k in range(group):
            moves = child_moves(rng, poses[int(rng.integers(len(poses)))], bool(rng.random() < 0.3), gesture,
                                float(rng.uniform(*play)), bool(rng.random() < 0.3), bool(rng.random() < 0.05))
            arrive = t + (0.0 if k == 0 else float(rng.uniform(2.0, 8.0)))
            x = (-0.55 if k == 0 else 0.55) if group == 2 else float(rng.uniform(-0.3, 0.3))
            visit.append(Visitor(user, arrive, moves, x=x, z=float(rng.uniform(1.8, 2.6)),
                                 height=float(rng.uniform(1.0, 1.45)), side=1.0 if x >= 0 else -1.0,
                                 goodbye=bool(rng.random() < 0.7), seed=seed * 7919 + user))
            user += 1
        end = max(v.leave for v in visit)
        if end > seconds - 30.0:
            break
        visitors += visit
        t = end + float(rng.uniform(*gap))
    # Outages: spread through the day; each one either in a gap or over a child mid-visit.
    n = int(seconds // outage_every)
    for i in range(n):
        centre = (i + 0.5) * outage_every
        outages.append(Outage(float(centre + rng.uniform(-0.3, 0.3) * outage_every), float(rng.uniform(15.0, 25.0))))
    return VisitPlan(visitors, outages, float(seconds))


class SimulatedBridge(OscKinectBridge):
    """An OSCeleton bridge fed by a :class:`VisitPlan` on a simulated clock: :meth:`feed`
    decodes every frame due up to ``now`` (FRAME_RATE per child) with the bridge's own
    ``handle_datagram``; nothing listens on a socket. During an outage nothing is fed."""

    def __init__(self, plan: VisitPlan) -> None:
        super().__init__("osceleton", port=0)
        self.plan = plan
        self._frame = 0
        self._said: set = set()
        self._lo = 0
        self.sent = 0

    def _start(self) -> None:  # no socket: the plan feeds the decoder
        self.link(True)

    def _stop(self) -> None:
        pass

    def feed(self, now: float) -> None:
        while (self._frame + 1) / FRAME_RATE <= now:
            self._frame += 1
            t = self._frame / FRAME_RATE
            if self.plan.outage_at(t) is not None:
                continue
            epoch = self.plan.epoch(t)
            for v in self._present(t):
                uid = v.user + 1000 * epoch
                for data in osceleton_datagrams(v, t, uid):
                    self.handle_datagram(data, t)
                    self.sent += 1
            for v in self._gone(t):
                uid = v.user + 1000 * epoch
                self.handle_datagram(oscwire.encode_message("/lost_user", uid), t)

    def _present(self, t: float) -> list[Visitor]:
        # Visitors are in arrival order: those before ``_lo`` are gone and said goodbye to.
        vs = self.plan.visitors
        while self._lo < len(vs) and vs[self._lo].leave + 1.0 < t and (
                not vs[self._lo].goodbye or vs[self._lo].user in self._said):
            self._lo += 1
        out = []
        for v in vs[self._lo:]:
            if v.arrive > t:
                break
            if v.leave > t:
                out.append(v)
        return out

    def _gone(self, t: float) -> list[Visitor]:
        """Visitors the bridge says goodbye to at t (1 s after they walked out)."""
        out = []
        for v in self.plan.visitors[self._lo:]:
            if v.arrive > t:
                break
            if v.goodbye and v.user not in self._said and t >= v.leave + 1.0:
                self._said.add(v.user)
                out.append(v)
        return out
