"""``animesh kiosk --check``: what a technician learns before the kiosk starts, each answer
from trying the thing itself, not from reading the config.

:func:`check_config` tries, for a config :func:`app.kiosk.config.load_config` already accepted:
the state folder and the log can be written (a file is made and removed); the status address
resolves and its port can be bound (bound and released at once); no two devices listen on one
port; each device answers where its route can tell (a listener's port is bound and released,
a Leap service is connected to, a serial path exists); each creature loads and each attract
stream reads. It returns the problems (one line each, naming the table and key) and the notes
(what worked, said out loud, e.g. that an empty config means every default).
"""
from __future__ import annotations

import os
import socket
import tempfile

from animesh.devices.routes import split_route
from animesh.engine.errors import UserError
from animesh.scenes.loaders import SCENES, load_stream, load_target

UDP_ROUTES = ("osceleton", "kinectv2-osc", "nimate", "vmc")


def _existing_parent(path: str) -> str:
    p = os.path.abspath(path)
    while not os.path.exists(p):
        up = os.path.dirname(p)
        if up == p:
            break
        p = up
    return p


def _writable_dir(path: str) -> str:
    """"" when a file can be made in folder ``path`` (or in the folder it would be made in);
    else why not."""
    if os.path.exists(path) and not os.path.isdir(path):
        return f"{path} is not a folder"
    where = path if os.path.isdir(path) else _existing_parent(path)
    if not os.path.isdir(where):
        return f"{where} is not a folder"
    try:
        fd, probe = tempfile.mkstemp(prefix=".animesh-check-", dir=where)
    except OSError as e:
        return f"cannot write in {where}: {e.strerror or e}"
    os.close(fd)
    os.unlink(probe)
    return ""


def _writable_file(path: str) -> str:
    if os.path.isdir(path):
        return f"{path} is a folder"
    if os.path.exists(path):
        try:
            with open(path, "ab"):
                pass
        except OSError as e:
            return f"cannot append to {path}: {e.strerror or e}"
        return ""
    return _writable_dir(os.path.dirname(path))


def _bind(host: str, port: int, kind: int) -> str:
    """"" when ``port`` on ``host`` can be bound (released at once); else why not."""
    try:
        infos = socket.getaddrinfo(host, port, type=kind)
    except (OSError, UnicodeError) as e:
        return f"{host} is not an address of this machine ({getattr(e, 'strerror', None) or e})"
    family, _, _, _, addr = infos[0]
    s = socket.socket(family, kind)
    try:
        if kind == socket.SOCK_STREAM:  # as the status server binds (http.server reuses the address)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(addr)
    except OSError as e:
        taken = " (another program has it)" if e.errno == 98 else ""
        return f"cannot bind {host}:{port}: {e.strerror or e}{taken}"
    finally:
        s.close()
    return ""


def check_config(cfg, empty: bool = False) -> tuple[list[str], list[str]]:
    """(problems, notes) for config ``cfg`` (see the module docstring); ``empty``: the file
    set no key at all."""
    path = cfg.path
    problems: list[str] = []
    notes: list[str] = []
    if empty:
        notes.append("the file sets no key: every key is at its default (animesh kiosk --print-config lists them)")
    why = _writable_dir(cfg.state_dir)
    if why:
        problems.append(f"{path}: [kiosk] state_dir: {why}")
    else:
        why = _writable_file(cfg.log.file)
        if why:
            problems.append(f"{path}: [log] file: {why}")
    if cfg.status.listen is not None:
        host, port = cfg.status.listen
        why = _bind(host, port, socket.SOCK_STREAM)
        if why:
            problems.append(f"{path}: [status] listen {host}:{port}: {why}")
        else:
            notes.append(f"status endpoint: http://{host}:{port}/status can be served")
    listeners: dict[tuple, int] = {}
    for i, d in enumerate(cfg.devices):
        route, arg = split_route(d.route)
        where = f"{path}: [[device]] {i + 1}"
        if route.name in UDP_ROUTES:
            port = d.port if d.port is not None else route.default_port
            host = socket.gethostbyname(d.listen) if _resolves(d.listen) else d.listen
            other = next((n for (h, p), n in listeners.items()
                          if p == port and (h == host or "0.0.0.0" in (h, host))), None)
            if other is not None:
                problems.append(f"{where} port {port}: [[device]] {other} listens on it too "
                                f"(give each device a port of its own)")
                continue
            listeners[(host, port)] = i + 1
        try:
            ok, what = route.check(arg, d.port, d.listen)
        except UserError as e:
            ok, what = False, str(e)
        if ok:
            notes.append(f"[[device]] {i + 1} {d.route}: {what}")
        else:
            key = "port" if route.name in UDP_ROUTES or route.name == "leap" else "route"
            problems.append(f"{where} {key}: {what}")
    for i, c in enumerate(cfg.creatures):
        where = f"{path}: [[creature]] {i + 1}"
        if c.target not in SCENES:
            try:
                load_target(c.target)
            except UserError as e:
                problems.append(f"{where} target: {_first_line(e)}")
            except Exception as e:  # a loader's own failure is the file's fault here
                problems.append(f"{where} target: cannot load {c.target}: {type(e).__name__}: {_first_line(e)}")
        if c.attract_stream:
            try:
                load_stream(c.attract_stream)
            except UserError as e:
                problems.append(f"{where} attract_stream: {_first_line(e)}")
            except Exception as e:
                problems.append(f"{where} attract_stream: cannot read {c.attract_stream}: "
                                f"{type(e).__name__}: {_first_line(e)}")
    return problems, notes


def _resolves(host: str) -> bool:
    try:
        socket.gethostbyname(host)
    except (OSError, UnicodeError):
        return False
    return True


def _first_line(e: BaseException) -> str:
    text = str(e).splitlines()[0] if str(e) else type(e).__name__
    return text if len(text) <= 300 else text[:297] + "..."
