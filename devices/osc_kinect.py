"""Kinect through the OSC bridges Linux users run: OSCeleton (and the bridges that speak it),
KinectV2-OSC and NI mate.

All are decoded from raw datagrams (:mod:`devices.oscwire`), because NI mate's addresses lack
the leading slash that python-osc's dispatcher needs.

- **OSCeleton** (port 7110): ``/joint s i f f f [f]`` = joint name, user id, x, y, z
  [, confidence], one bundle per user per frame; ``/new_user i``, ``/new_skel i``,
  ``/lost_user i``. Quartz mode ``/joint/{name}/{user} f f f`` too. Zillode's
  OSCeleton-KinectSDK on the same route: ``/joint s i i f f f f d`` = joint name, sensor, user,
  x, y, z (y downwards, as it sends it), confidence, time in milliseconds (one route per sensor).
  Joint names are OpenNI's (``r_shoulder``...), decoded into the Kinect v1 set; ``HipCenter``,
  when not sent, is the midpoint of the hips.
- **KinectV2-OSC** (port 12345): ``/bodies/{id}/joints/{Name} f f f s`` = x, y, z, tracking
  state (Tracked 1, Inferred 0.5, NotTracked 0 confidence), Kinect v2 joint names.
- **NI mate** (port 7000 by default; any): ``{Joint}`` or ``{Joint}_{user}`` with 3 floats
  (basic) or 7 (basic + orientation, position first), names such as ``Left_Hand``; a
  ``/NI_mate_sync`` message ends a frame.

Units: metres, centimetres, millimetres or OSCeleton's normalised 0-1, given (``units``) or
worked out from the first frame that shows a head and a torso (:mod:`devices.body_units`).
Frames always carry metres (topology units 1); ``bridge.unit`` says what the bridge sent,
``bridge.units_problem`` why no unit fits, in words a technician can act on.

Frames: one per person, assembled from the per-joint messages. A frame ends at the end of its
bundle, at a sync marker, when a joint repeats, when a Zillode time changes, when every joint
seen in the last second has arrived (bridges that send one message per joint), or when no
message came for it for 50 ms (250 ms while it lacks joints earlier frames held). Each joint keeps its own last-seen time, so a partial frame never changes
what later frames may hold. Joints a frame lacks are absent (confidence 0, NaN), except the
Kinect v1 hip centre and wrists, which OpenNI does not send: they are put between the hips, and
on the forearm between elbow and hand.

Time: a frame's device time is its bundle's time tag when that is a real time (not OSC's
"immediately", not before 1970) or Zillode's milliseconds; otherwise, or once a person's device
times stop rising, the arrival time.

People: :class:`OscKinectBridge` is a Source for the first person it tracks (the primary
performer, kept until lost). ``bridge.people`` maps each person's id (the bridge's user or body
id) to their own :class:`PersonSource`. OpenNI hands a freed id to the next visitor: a
``/new_user`` (or joints) for an id that was lost or already performed starts a new
PersonSource under that id (the old one is closed), so nobody inherits a previous visitor.
"""
from __future__ import annotations

import math
import re
import threading

import numpy as np

from animesh.devices import body_units, joint_sets, oscwire
from animesh.devices.live import LiveSource, OscUdpSource
from animesh.devices.source import LOST, PLAUSIBLE_POSITION_M, Topology

NTP_EPOCH_OFFSET = 2208988800  # seconds from 1900 (NTP) to 1970 (Unix)
STATE_CONFIDENCE = {"tracked": 1.0, "inferred": 0.5, "nottracked": 0.0}
BRIDGES = {"osceleton": 7110, "kinectv2-osc": 12345, "nimate": 7000}
FRAME_TIMEOUT = 0.05
PARTIAL_TIMEOUT = 0.25  # a frame of bare messages that lacks joints the last frames held
EXPECT_WINDOW = 1.0   # seconds: a joint seen this recently is expected in a frame of bare messages
RESTART_S = 2.0       # a device time this far back is a restarted bridge, not an old frame
MAX_PERSON_ID = 65535  # OpenNI/NiTE user ids are 16-bit (numbered from 1; a restarted bridge counts on)
MAX_SDK_PERSON_ID = 2 ** 31 - 1  # Kinect SDK tracking ids (Zillode's bridge)
MAX_PEOPLE = 16       # people followed at once (a Kinect v2 tracks 6); a newcomer replaces a lost one
WRIST_ALONG_FOREARM = 0.75
UNITS_PATIENCE = 90   # frames without a head and a torso before the status says the units are unknown
_FLOAT_UNITS = {1.0: "m", 0.01: "cm", 0.001: "mm"}
_UPPER = {"osceleton": ("Head", "ShoulderCenter"), "kinectv2-osc": ("Head", "Neck", "SpineShoulder")}
_LOWER = {"osceleton": ("Spine", "HipCenter", "HipLeft", "HipRight"),
          "kinectv2-osc": ("SpineBase", "SpineMid", "HipLeft", "HipRight")}


def timetag_seconds(timetag: int) -> float | None:
    """A bundle's NTP time tag as Unix seconds, or None when it is no time: OSC's "immediately"
    (1) or anything before 1970 (a bridge that fills the tag with a counter)."""
    secs = int(timetag) >> 32
    if timetag == oscwire.IMMEDIATE or secs < NTP_EPOCH_OFFSET:
        return None
    return secs - NTP_EPOCH_OFFSET + (int(timetag) & 0xFFFFFFFF) / 2 ** 32


class PersonSource(LiveSource):
    """One tracked person of a bridge (frames come from the bridge's listener thread)."""

    lost_after = 2.0

    def __init__(self, name: str, topology: Topology, person_id) -> None:
        super().__init__(name, topology)
        self.person_id = person_id

    def _start(self) -> None:
        self.link(True)

    def _stop(self) -> None:
        pass


class _Frame:
    """The joints of one person's frame gathered so far, as the bridge sent them."""

    def __init__(self, joint_count: int, arrival: float) -> None:
        self.raw = np.full((joint_count, 3), np.nan)
        self.conf = np.zeros(joint_count, dtype=np.float32)
        self.seen: set[int] = set()
        self.first = self.last = arrival
        self.t_device: float | None = None


class _Body:
    """What the bridge keeps of one person between frames."""

    def __init__(self, joint_count: int) -> None:
        self.seen_at = np.full(joint_count, -np.inf)  # arrival of the last frame that held each joint
        self.frame: _Frame | None = None
        self.expected: set[int] = set()  # joints seen in the last second: a frame holding them is whole
        self.last_device: float | None = None
        self.device_clock = True  # False once its device times stopped rising: arrival times
        self.lost = False
        self.frames = 0


def _unit_name(units) -> str:
    if isinstance(units, (int, float)) and not isinstance(units, bool):
        if float(units) in _FLOAT_UNITS:
            return _FLOAT_UNITS[float(units)]
        raise ValueError(f"units {units!r}: expected 1, 0.01 or 0.001 metres per unit")
    return body_units.parse_units(units)


class OscKinectBridge(OscUdpSource):
    """Listener for one bridge ``kind`` ("osceleton", "kinectv2-osc", "nimate").

    port None → the bridge's usual port; 0 → a free port (``self.port`` after ``open``);
    units: "m", "cm", "mm", "normalised" or "auto" (worked out from the first frames);
    capacity: frames the queue holds between polls (a flood drops the oldest, counted)."""

    lost_after = 5.0

    def __init__(self, kind: str = "osceleton", port: int | None = None, listen: str = "127.0.0.1",
                 units="m", capacity: int = 1024) -> None:
        if kind not in BRIDGES:
            raise ValueError(f"unknown OSC Kinect bridge {kind!r} (one of {', '.join(BRIDGES)})")
        rows = joint_sets.KINECT_V2 if kind == "kinectv2-osc" else joint_sets.KINECT_V1
        self.kind = kind
        self._skeleton = joint_sets.skeleton(rows)
        self._index = {n: i for i, n in enumerate(self._skeleton.names)}
        self._lookup = self._build_lookup()
        self._joint_cache: dict[str, int | None] = {}
        super().__init__(kind, self._topology(), capacity)
        self.units_mode = _unit_name(units)
        self.unit: str | None = None if self.units_mode == body_units.AUTO else self.units_mode
        self.units_how = "given" if self.unit else ""
        self.units_problem = ""
        self.units_waiting = 0  # frames left out while the units were not known
        self._units_checked = self.unit is None
        group = "kinectv2-osc" if kind == "kinectv2-osc" else "osceleton"
        self._upper = [self._index[n] for n in _UPPER[group]]
        self._lower = [self._index[n] for n in _LOWER[group]]
        self.listen = listen
        self.port = BRIDGES[kind] if port is None else int(port)
        self.people: dict[object, PersonSource] = {}
        self.dialect = ""  # "osceleton" or "kinectsdk" once a /joint message said which
        self.ignored = 0  # messages for joints or addresses this bridge does not use
        self.recycled = 0  # ids the bridge handed to a new person
        self._bodies: dict[object, _Body] = {}
        self._touched: set = set()
        self._in_bundle = False
        self._primary = None
        self._rx_lock = self._plock = threading.RLock()
        self._rx: oscwire.UdpReceiver | None = None

    def _topology(self) -> Topology:
        # Kinect camera space: +Y up, the sensor looks along +Z (toward the performer); metres.
        return Topology(self._skeleton, units=1.0, forward=np.array([0.0, 0.0, 1.0]), kind="positions")

    @property
    def units_status(self) -> dict:
        """What a status line says about units: {"units", "how", "problem"}."""
        return {"units": self.unit or "unknown", "how": self.units_how or "not worked out yet",
                "problem": self.units_problem}

    def _build_lookup(self) -> dict[str, int]:
        """Normalised incoming joint name → joint index."""
        table = {}
        for name, i in self._index.items():
            table[name.lower()] = i
        if self.kind != "kinectv2-osc":
            for alias, name in joint_sets.OPENNI_TO_V1.items():
                table[alias] = self._index[name]
        return table

    def _joint(self, raw: str) -> int | None:
        # Bridges send the same few names over and over: remember each answer (bounded, so a
        # peer sending random names cannot grow it).
        try:
            return self._joint_cache[raw]
        except KeyError:
            pass
        j = self._normalised_joint(raw)
        if len(self._joint_cache) < 512:
            self._joint_cache[raw] = j
        return j

    def _normalised_joint(self, raw: str) -> int | None:
        key = raw.strip("/").lower()
        if key.startswith("skeleton_"):
            key = key[len("skeleton_"):]
        if key.startswith("joint_"):
            key = key[len("joint_"):]
        key = key.replace("left_", "l_").replace("right_", "r_")
        return self._lookup.get(key)

    # -- listener (devices.live.OscUdpSource) -------------------------------------------
    def handle_datagram(self, data: bytes, arrival: float) -> None:
        self._in_bundle = data.startswith(oscwire.BUNDLE_TAG)
        super().handle_datagram(data, arrival)

    def _after_datagram(self, messages, data: bytes, arrival: float) -> None:
        # One bundle per user per frame: the end of a bundle ends its people's frames.
        touched, self._touched = self._touched, set()
        if self._in_bundle or len(messages) > 1:
            for pid in touched:
                self._flush(pid, arrival)

    def _message(self, m: oscwire.Message, arrival: float) -> None:
        addr, args = m.address, m.args
        t_dev = timetag_seconds(m.timetag)
        if self.kind == "osceleton":
            if addr == "/joint" and len(args) >= 8 and isinstance(args[0], str) \
                    and isinstance(args[1], int) and isinstance(args[2], int):
                # Zillode's OSCeleton-KinectSDK: name, sensor, user, x, y (downwards), z, confidence, ms
                self.dialect = "kinectsdk"
                x, y, z = (float(c) for c in args[3:6])
                ms = float(args[7])
                self._add(int(args[2]), args[0], (x, -y, z), float(args[6]), arrival,
                          ms / 1000.0 if math.isfinite(ms) else None, by_time=True)
            elif addr == "/joint" and len(args) >= 5 and isinstance(args[0], str):
                self.dialect = self.dialect or "osceleton"
                conf = float(args[5]) if len(args) > 5 else 1.0
                self._add(int(args[1]), args[0], args[2:5], conf, arrival, t_dev)
            elif addr.startswith("/joint/") and len(args) >= 3:
                _, _, name, user = addr.split("/", 3)
                self._add(int(user), name, args[:3], 1.0, arrival, t_dev)
            elif addr in ("/new_user", "/new_skel") and args:
                self._hello(int(args[0]), recycle=addr == "/new_user")
            elif addr == "/lost_user" and args:
                self._lose(int(args[0]), arrival)
            else:
                self.ignored += 1
        elif self.kind == "kinectv2-osc":
            parts = addr.split("/")
            if len(parts) == 5 and parts[1] == "bodies" and parts[3] == "joints" and len(args) >= 3:
                state = str(args[3]).lower() if len(args) > 3 else "tracked"
                self._add(parts[2], parts[4], args[:3], STATE_CONFIDENCE.get(state, 0.0), arrival, t_dev)
            else:
                self.ignored += 1
        else:
            key = addr.strip("/")
            if key.lower() == "ni_mate_sync":
                for pid in list(self._bodies):
                    self._flush(pid, arrival)
                return
            user = 1
            if args and isinstance(args[0], int):
                user, args = args[0], args[1:]
            match = re.fullmatch(r"(.*?)_(\d+)", key)
            if match and self._joint(match.group(1)) is not None:
                key, user = match.group(1), int(match.group(2))
            if len(args) in (3, 7):
                self._add(user, key, args[:3], 1.0, arrival, t_dev)
            else:
                self.ignored += 1

    def _admit(self, pid) -> bool:
        """Whether frames of person ``pid`` are taken: a plausible id (a small whole number, a
        Kinect SDK tracking id from Zillode's bridge, or a Kinect v2 body id: digits), and room
        among the people followed (the oldest lost person makes room). A refused id is a
        counted fault."""
        if pid in self.people or pid in self._bodies:
            return True
        if isinstance(pid, int):
            ok = 0 <= pid <= (MAX_SDK_PERSON_ID if self.dialect == "kinectsdk" else MAX_PERSON_ID)
        else:
            ok = isinstance(pid, str) and pid.isdigit() and len(pid) <= 20
        if not ok:
            self.fault(f"person id {str(pid)[:24]!r} is not one a bridge sends")
            return False
        if len(self.people.keys() | self._bodies.keys()) >= MAX_PEOPLE:
            lost = [k for k, p in self.people.items() if p.status.state == LOST and k != self._primary]
            if not lost:
                self.fault(f"person {pid}: already following {MAX_PEOPLE} people")
                return False
            self.people.pop(lost[0]).close()
            self._bodies.pop(lost[0], None)
        return True

    def _person(self, pid) -> PersonSource:
        p = self.people.get(pid)
        if p is None:
            p = PersonSource(f"{self.kind}:{pid}", self._topology(), pid)
            p.open()
            self.people[pid] = p
        return p

    def _body(self, pid) -> _Body:
        body = self._bodies.get(pid)
        if body is not None and body.lost:
            self._new_life(pid)  # joints for an id the bridge lost: a recycled id
            body = None
        if body is None:
            body = self._bodies[pid] = _Body(self._skeleton.joint_count)
        return body

    def _new_life(self, pid) -> None:
        """Id ``pid`` now belongs to someone new: a fresh PersonSource and body."""
        old = self.people.pop(pid, None)
        self._bodies.pop(pid, None)
        if old is not None:
            self.recycled += 1
            old.close()
        if self._primary == pid:
            self._primary = None

    def _hello(self, pid, recycle: bool) -> None:
        """``/new_user`` (recycle: a known id that was lost or already sent frames is someone
        new) or ``/new_skel`` (calibrated: the same person, unless they were lost)."""
        if not self._admit(pid):
            return
        body = self._bodies.get(pid)
        if pid in self.people and (body is None or body.lost or (recycle and body.frames)):
            self._new_life(pid)
        self._person(pid)
        if pid not in self._bodies:
            self._bodies[pid] = _Body(self._skeleton.joint_count)

    def forget(self, pid) -> bool:
        """Drop person ``pid`` (their PersonSource, closed, and any frame half assembled), so a
        bridge that runs for months keeps no one it stopped tracking; if they come back they
        are a new PersonSource. True when the person was known."""
        with self._rx_lock:
            p = self.people.pop(pid, None)
            self._bodies.pop(pid, None)
            if self._primary == pid:
                self._primary = None
        if p is not None:
            p.close()
        return p is not None

    def _lose(self, pid, arrival: float) -> None:
        self._flush(pid, arrival)
        body = self._bodies.get(pid)
        if body is not None:
            body.lost = True
        p = self.people.get(pid)
        if p is not None:
            p.link(False, LOST, f"the bridge lost user {pid}")
        if self._primary == pid:
            self._primary = None

    def _add(self, pid, name: str, xyz, conf: float, arrival: float, t_dev, by_time: bool = False) -> None:
        j = self._joint(name)
        if j is None:
            self.ignored += 1
            return
        try:
            x, y, z = (float(c) for c in xyz)
        except (TypeError, ValueError):
            self.fault(f"joint {name!r} of {pid}: coordinates are not numbers")
            return
        if not self._admit(pid):
            return
        body = self._body(pid)
        fr = body.frame
        if fr is not None and (j in fr.seen and not self._in_bundle
                               or by_time and t_dev is not None and fr.t_device not in (None, t_dev)):
            self._flush(pid, arrival)
            body = self._body(pid)  # a frame of garbage alone leaves no body behind
            fr = None
        if fr is None:
            fr = body.frame = _Frame(self._skeleton.joint_count, arrival)
        fr.last = arrival
        if fr.t_device is None:
            fr.t_device = t_dev
        fr.seen.add(j)
        self._touched.add(pid)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(conf)):
            self.fault(f"non-finite value for joint {name!r} of {pid}")
            fr.raw[j] = np.nan
            fr.conf[j] = 0.0
        elif self.unit is not None and self._far(self.unit, (x, y, z)):
            self.fault(f"joint {name!r} of {pid}: position {max(abs(x), abs(y), abs(z)):.3g} {self.unit} "
                       f"from the device, beyond {PLAUSIBLE_POSITION_M:g} m")
            fr.raw[j] = np.nan
            fr.conf[j] = 0.0
        else:
            fr.raw[j] = (x, y, z)
            fr.conf[j] = np.float32(min(max(conf, 0.0), 1.0))
        if not self._in_bundle and body.expected and len(fr.seen) >= len(body.expected) \
                and fr.seen >= body.expected:
                self._flush(pid, arrival)

    # -- units ------------------------------------------------------------------------------
    def _decide_units(self, raw: np.ndarray, conf: np.ndarray) -> None:
        """Work out (or check the given) units from one frame as the bridge sent it."""
        ok = (conf > 0) & np.all(np.isfinite(raw), axis=1) & np.all(np.abs(raw) < 1e7, axis=1)
        upper = [i for i in self._upper if ok[i]]
        lower = [i for i in self._lower if ok[i]]
        if int(ok.sum()) < 4 or not upper or not lower:
            if self.unit is None:
                self.units_waiting += 1
                if self.units_waiting == UNITS_PATIENCE:
                    self._units_problem(f"no frame with a head and a torso in {UNITS_PATIENCE} frames: the units "
                                        f"cannot be worked out; give them (units=m, cm, mm or normalised)")
            return
        unit, why = body_units.detect(raw[ok], raw[upper], raw[lower])
        if self.unit is None:
            if unit is None:
                self.units_waiting += 1
                self._units_problem(why + "; give the units (units=m, cm, mm or normalised) if they are known")
                return
            self.unit = unit
            self.units_how = f"worked out from {why} in frame {self.units_waiting + 1}"
            self.units_problem = ""
            return
        self._units_checked = True
        if not body_units.fits(self.unit, raw[ok], raw[upper], raw[lower]):
            self._units_problem(f"units {self.unit} were given, but "
                                + (f"the values look like {unit}" if unit else why.removeprefix("the ")))
        elif unit != self.unit and why.startswith("a whole") and not body_units.whole(
                self.unit, raw[ok], raw[upper], raw[lower]):
            self._units_problem(f"units {self.unit} were given, but the values look like {unit}")

    @staticmethod
    def _far(unit: str, xyz) -> bool:
        return bool(np.any(np.abs(body_units.to_metres(unit, np.asarray(xyz, dtype=np.float64))) > PLAUSIBLE_POSITION_M))

    def _units_problem(self, why: str) -> None:
        if why != self.units_problem:
            self.units_problem = why
            if self.units_mode == body_units.AUTO:
                self.fault(why)  # frames are left out: a fault once per new reason, not per frame

    def _flush(self, pid, arrival: float) -> None:
        body = self._bodies.get(pid)
        fr = body.frame if body is not None else None
        if fr is None:
            return
        body.frame = None
        body.seen_at[list(fr.seen)] = fr.last
        body.expected = set(np.flatnonzero(body.seen_at >= fr.last - EXPECT_WINDOW).tolist())
        raw, conf = fr.raw, fr.conf
        if self.unit is None or not self._units_checked:
            self._decide_units(raw, conf)
        if self.unit is None:
            if pid not in self.people:
                del self._bodies[pid]
            return
        pos = body_units.to_metres(self.unit, raw)
        far = np.any(np.abs(pos) > PLAUSIBLE_POSITION_M, axis=1) & (conf > 0)
        for j in np.flatnonzero(far):
            self.fault(f"joint {self._skeleton.names[j]!r} of {pid}: position "
                       f"{float(np.max(np.abs(raw[j]))):.3g} {self.unit} from the device, beyond "
                       f"{PLAUSIBLE_POSITION_M:g} m")
        conf = np.where(far, np.float32(0.0), conf).astype(np.float32)
        pos[far] = np.nan
        if not np.any(conf > 0) and pid not in self.people:
            # Every joint of it was refused and nobody has that id: garbage, not a new person.
            # (A person already tracked gets the frame, every joint absent: they are there
            # but not seen, which is what a kiosk's "come closer" is for.)
            del self._bodies[pid]
            return
        if self.kind != "kinectv2-osc":
            hc, hl, hr = (self._index[n] for n in ("HipCenter", "HipLeft", "HipRight"))
            if conf[hc] == 0 and conf[hl] > 0 and conf[hr] > 0:
                pos[hc] = 0.5 * (pos[hl] + pos[hr])
                conf[hc] = min(conf[hl], conf[hr])
            # OSCeleton sends elbows and hands but no wrists: put a missing wrist on the forearm,
            # where Kinect v1 has it (0.25 m of the 0.33 m elbow → hand), so the arm stays a chain.
            for side in ("Left", "Right"):
                w, el, ha = (self._index[n + side] for n in ("Wrist", "Elbow", "Hand"))
                if conf[w] == 0 and conf[el] > 0 and conf[ha] > 0:
                    pos[w] = pos[el] + WRIST_ALONG_FOREARM * (pos[ha] - pos[el])
                    conf[w] = min(conf[el], conf[ha])
        t_dev = self._device_time(pid, body, fr)
        person = self._person(pid)
        body.frames += 1
        person.emit(t_dev, fr.last, positions=pos, confidence=conf)
        if self._primary is None or self.people[self._primary].status.state == LOST:
            self._primary = pid
        if pid == self._primary:
            self.emit(t_dev, fr.last, positions=pos.copy(), confidence=conf.copy())

    def _device_time(self, pid, body: _Body, fr: _Frame) -> float:
        """The frame's device time: its own when it has one that rises (or jumps back as a
        restarted bridge does), else its arrival."""
        t = fr.t_device
        if t is not None and body.device_clock and body.last_device is not None \
                and body.last_device - RESTART_S <= t <= body.last_device:
            body.device_clock = False
            self.fault(f"person {pid}: the bridge's frame times stopped rising ({t:.6f} s after "
                       f"{body.last_device:.6f} s); using arrival times")
        if t is None or not body.device_clock:
            return fr.last
        body.last_device = t
        return t

    def _on_poll(self, now: float) -> None:
        with self._plock:
            for pid, body in list(self._bodies.items()):
                # A frame still missing joints earlier frames held waits longer: the sender (or
                # this process's listener, on a busy machine) may be a few frames' time late.
                wait = PARTIAL_TIMEOUT if body.expected else FRAME_TIMEOUT
                if body.frame is not None and now - body.frame.last > wait:
                    self._flush(pid, body.frame.last)

    @property
    def primary(self):
        """The stable id of the person this source's own frames follow (None before any)."""
        return self._primary
