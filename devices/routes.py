"""The registry of device routes: route name → factory, and an availability check with a reason.

Route names (``animesh devices`` lists them, ``animesh record --device`` takes them):
``osceleton``, ``kinectv2-osc``, ``nimate``, ``vmc`` (UDP listeners), ``leap`` (WebSocket
client), ``serial:PATH``, ``spacemouse``, ``hid:MAPPING.json``, ``azure-kinect``, and the
recorded ones ``leap-playback:FILE.json`` and ``recording:FILE.mcap[#STREAM]``.
Listeners bind 127.0.0.1 unless ``listen`` says otherwise.

Options follow the route after ``?``: the Kinect OSC routes take ``units`` (``m``, ``cm``,
``mm``, ``normalised`` or ``auto``, the default: worked out from the first frames), e.g.
``osceleton?units=mm``. Every command that takes a route takes them, and the kiosk's
``units`` key writes the same option.
"""
from __future__ import annotations

import os
import socket
from dataclasses import dataclass
from typing import Callable

from animesh.devices import azure_kinect, body_units, hid_spacemouse
from animesh.devices.azure_kinect import AzureKinectSource
from animesh.devices.clip_source import RecordingSource
from animesh.devices.hid_spacemouse import HidMapping, HidSource
from animesh.devices.leap import LeapPlaybackSource, LeapSource
from animesh.devices.live import EngineFeed, wait_for_topology
from animesh.devices.osc_kinect import OscKinectBridge
from animesh.devices.serial_rig import SerialRigSource
from animesh.devices.source import Source
from animesh.devices.vmc import VmcSource
from animesh.engine.errors import UserError


@dataclass
class Route:
    name: str
    description: str
    default_port: int | None
    make: Callable[..., Source]  # (argument after ':', port, listen, **options) -> Source
    check: Callable[[str, int | None, str], tuple[bool, str]]
    takes_argument: bool = False
    options: tuple[str, ...] = ()  # keys the route takes after '?'


def _udp_check(default: int):
    def check(arg: str, port: int | None, listen: str) -> tuple[bool, str]:
        p = default if port is None else port
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind((listen, p))
        except OSError as err:
            return False, f"cannot listen on UDP {listen}:{p}: {err.strerror or err}"
        finally:
            s.close()
        return True, f"ready to listen on UDP {listen}:{p} (the bridge sends there)"
    return check


def _osc(kind: str):
    def make(arg, port, listen, units: str = body_units.AUTO):
        return OscKinectBridge(kind, port=port, listen=listen, units=units)
    return make


def _vmc(arg, port, listen):
    return VmcSource(port=port, listen=listen)


def _leap(arg, port, listen):
    host = "127.0.0.1" if listen in ("0.0.0.0", "") else listen
    return LeapSource(f"ws://{host}:{port or 6437}/v6.json")


def _leap_check(arg, port, listen) -> tuple[bool, str]:
    host = "127.0.0.1" if listen in ("0.0.0.0", "") else listen
    p = port or 6437
    try:
        with socket.create_connection((host, p), timeout=0.2):
            return True, f"a WebSocket service answers on {host}:{p}"
    except OSError as err:
        return False, f"no Leap service on {host}:{p} ({err.strerror or err}); start leapd / the Ultraleap service"


def _serial(arg, port, listen):
    if not arg:
        raise UserError("serial route needs a path: serial:/dev/ttyACM0")
    return SerialRigSource(arg)


def _serial_check(arg, port, listen) -> tuple[bool, str]:
    if arg:
        return (os.path.exists(arg), f"{arg} exists" if os.path.exists(arg) else f"{arg} does not exist (rig unplugged?)")
    try:
        from serial.tools import list_ports
        ports = [p.device for p in list_ports.comports()]
    except Exception as err:
        return False, f"pyserial cannot list ports: {err}"
    if not ports:
        return False, "no serial ports found; use serial:PATH (e.g. a pty from python -m animesh.devices.rig_simulator)"
    return True, "serial ports: " + ", ".join(ports)


def _spacemouse(arg, port, listen):
    return HidSource()


def _spacemouse_check(arg, port, listen):
    return hid_spacemouse.availability()


def _hid(arg, port, listen):
    if not arg:
        raise UserError("hid route needs a mapping file: hid:my_controller.json")
    return HidSource(HidMapping.load(arg))


def _hid_check(arg, port, listen):
    if not arg:
        return False, "give a mapping file: hid:FILE.json"
    return hid_spacemouse.availability(HidMapping.load(arg))


def _azure(arg, port, listen):
    return AzureKinectSource()


def _azure_check(arg, port, listen):
    return azure_kinect.availability()


def _file_check(arg, port, listen):
    path = arg.split("#", 1)[0]
    if not path:
        return False, "give a file: ROUTE:FILE"
    return (os.path.isfile(path), f"{path} found" if os.path.isfile(path) else f"{path} not found")


def _leap_playback(arg, port, listen):
    return LeapPlaybackSource(arg)


def _recording(arg, port, listen):
    path, _, stream = arg.partition("#")
    import time
    return RecordingSource(path, stream or None, start=time.monotonic())


ROUTES: dict[str, Route] = {r.name: r for r in [
    Route("osceleton", "Kinect v1 via OSCeleton (/joint sifff: m, mm or normalised) or Zillode's KinectSDK "
          "bridge (/joint siiffffd)", 7110, _osc("osceleton"), _udp_check(7110), options=("units",)),
    Route("kinectv2-osc", "Kinect v2 via KinectV2-OSC (/bodies/{id}/joints/{Name})", 12345, _osc("kinectv2-osc"),
          _udp_check(12345), options=("units",)),
    Route("nimate", "Kinect via NI mate (slashless OSC addresses, /NI_mate_sync)", 7000, _osc("nimate"),
          _udp_check(7000), options=("units",)),
    Route("vmc", "VMC protocol receiver (VTuber trackers)", 39539, _vmc, _udp_check(39539)),
    Route("leap", "Leap Motion WebSocket v6", 6437, _leap, _leap_check),
    Route("serial", "serial puppet rig (docs/rig-protocol.md)", None, _serial, _serial_check, True),
    Route("spacemouse", "3Dconnexion SpaceMouse via hidapi", None, _spacemouse, _spacemouse_check),
    Route("hid", "other HID controller via a JSON mapping file", None, _hid, _hid_check, True),
    Route("azure-kinect", "Azure Kinect body tracking (pykinect_azure)", None, _azure, _azure_check),
    Route("leap-playback", "leapjs-playback JSON recording", None, _leap_playback, _file_check, True),
    Route("recording", "an animesh MCAP recording (FILE#STREAM)", None, _recording, _file_check, True),
]}


def parse_route(spec: str) -> tuple[Route, str, dict[str, str]]:
    """``NAME[:ARG][?KEY=VALUE&...]`` → (route, argument, options); UserError (one line) for an
    unknown route, a missing argument, or an option the route does not take or a bad value."""
    name, _, arg = spec.partition(":")
    name, _, query = name.partition("?")
    route = ROUTES.get(name)
    if route is None:
        raise UserError(f"unknown device route {spec[:80]!r}; routes: {', '.join(ROUTES)}")
    if route.options and not query and "?" in arg:
        arg, _, query = arg.partition("?")
    options: dict[str, str] = {}
    for item in filter(None, query.split("&")):
        key, eq, value = item.partition("=")
        if key not in route.options or not eq:
            takes = f"takes {', '.join(k + '=...' for k in route.options)}" if route.options else "takes no options"
            raise UserError(f"route {name!r}: option {item[:40]!r} is not one it takes ({takes})")
        if key == "units":
            try:
                value = body_units.parse_units(value)
            except ValueError as e:
                raise UserError(f"route {name!r}: {e}") from None
        options[key] = value
    if route.takes_argument and not arg:
        raise UserError(f"route {name!r} needs an argument: {name}:PATH")
    return route, arg, options


def split_route(spec: str) -> tuple[Route, str]:
    route, arg, _ = parse_route(spec)
    return route, arg


def with_units(spec: str, units: str | None) -> str:
    """``spec`` with its ``units`` option set to ``units`` (None or "auto": left as it is);
    UserError when the route takes no units or already names others."""
    if units is None:
        return spec
    units = body_units.parse_units(units)
    route, _, options = parse_route(spec)
    if "units" not in route.options:
        raise UserError(f"route {route.name!r} takes no units (only the Kinect OSC routes do)")
    if "units" in options:
        if options["units"] != units:
            raise UserError(f"route {spec[:80]!r} names units {options['units']}, and {units} was given too")
        return spec
    if units == body_units.AUTO:
        return spec
    return spec + ("&" if "?" in spec else "?") + f"units={units}"


def make_route(spec: str, port: int | None = None, listen: str = "127.0.0.1") -> Source:
    """The Source of a route, not opened yet."""
    route, arg, options = parse_route(spec)
    return route.make(arg, port, listen, **options)


def open_route(name: str, port: int | None = None, listen: str = "127.0.0.1") -> Source:
    """The Source of route ``name`` (e.g. "osceleton", "serial:/dev/ttyACM0"), opened. A route
    whose device is absent still opens; its status says connecting or lost, with the reason."""
    src = make_route(name, port, listen)
    src.open()
    return src


def open_engine_source(name: str, port: int | None = None, listen: str = "127.0.0.1", what: str = "--device"):
    """The route ``name`` opened as an engine loop consumes it: refused with one line when the
    device is gone or never says which joints it has; a live device on the monotonic clock comes
    wrapped in :class:`devices.live.EngineFeed`. ``what`` names the argument in messages."""
    src = open_route(name, port=port, listen=listen)
    up, state, reason = src.link_state() if hasattr(src, "link_state") else (True, "", "")
    if not up and state == "lost":
        src.close()
        raise UserError(f"{what} {name}: {reason}")
    if not wait_for_topology(src):
        src.close()
        raise UserError(f"{what} {name}: the device did not say which joints it has (no HELLO?)")
    return EngineFeed(src) if getattr(src, "t_engine_is_monotonic", False) else src


def check_route(spec: str, port: int | None = None, listen: str = "127.0.0.1") -> tuple[bool, str]:
    try:
        route, arg = split_route(spec)
        return route.check(arg, port, listen)
    except UserError as err:
        return False, str(err)
    except Exception as err:  # a check must never crash `animesh devices`
        return False, f"check failed: {type(err).__name__}: {err}"


def list_routes(listen: str = "127.0.0.1") -> list[dict]:
    """Every route with its availability: {"route", "description", "port", "available", "reason"}."""
    out = []
    for name, route in ROUTES.items():
        if route.takes_argument and name != "serial":
            ok, why = False, f"give {name}:FILE"
            if name == "hid":
                ok, why = False, "give hid:MAPPING.json (see devices/hid_spacemouse.py for the format)"
        else:
            try:
                ok, why = route.check("", None, listen)
            except Exception as err:
                ok, why = False, f"check failed: {type(err).__name__}: {err}"
        out.append({"route": name + (":PATH" if route.takes_argument else ""), "description": route.description,
                    "port": route.default_port, "available": bool(ok), "reason": why})
    return out
