"""Driving ``animesh studio`` on an X display as a person would, for the window tests, the
studio benchmark and the README's pictures: real pointer motion, clicks, drags and keys through
xdotool; what happened is read back from the studio's status file and its session log (never by
calling into the studio), and what it shows from the X server (XGetImage through ctypes).

``StudioRun(display, folder, *args)`` starts the studio in a child process with ``--status``
and ``--out`` in ``folder``; ``wait(pred)`` polls the status file until ``pred(status)`` holds
(so a loaded machine only makes a run slower, never wrong); ``click_widget(id)`` clicks the
centre of a panel widget the status file lists; ``key("ctrl+z")`` types a key.
"""
from __future__ import annotations

import ctypes
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from animesh.app.studio.match_actions import STALE_CANDIDATE


class _XImage(ctypes.Structure):
    _fields_ = [("width", ctypes.c_int), ("height", ctypes.c_int), ("xoffset", ctypes.c_int),
                ("format", ctypes.c_int), ("data", ctypes.c_void_p), ("byte_order", ctypes.c_int),
                ("bitmap_unit", ctypes.c_int), ("bitmap_bit_order", ctypes.c_int), ("bitmap_pad", ctypes.c_int),
                ("depth", ctypes.c_int), ("bytes_per_line", ctypes.c_int), ("bits_per_pixel", ctypes.c_int),
                ("red_mask", ctypes.c_ulong), ("green_mask", ctypes.c_ulong), ("blue_mask", ctypes.c_ulong)]


def _x11():
    x = ctypes.CDLL("libX11.so.6")
    x.XOpenDisplay.restype = ctypes.c_void_p
    x.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x.XDefaultRootWindow.restype = ctypes.c_ulong
    x.XDefaultRootWindow.argtypes = [ctypes.c_void_p]
    x.XGetImage.restype = ctypes.POINTER(_XImage)
    x.XGetImage.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_int, ctypes.c_int, ctypes.c_uint,
                            ctypes.c_uint, ctypes.c_ulong, ctypes.c_int]
    x.XDestroyImage.argtypes = [ctypes.POINTER(_XImage)]
    x.XCloseDisplay.argtypes = [ctypes.c_void_p]
    return x


def screenshot(display: str, window: int | None = None, rect=None) -> np.ndarray:
    """(H, W, 3) uint8 RGB of the display's root window (or ``window``), optionally only
    ``rect`` = (x, y, w, h) of it, as the X server has it."""
    x = _x11()
    d = x.XOpenDisplay(display.encode())
    if not d:
        raise RuntimeError(f"cannot open X display {display}")
    try:
        drawable = window if window is not None else x.XDefaultRootWindow(d)
        if rect is None:
            root, xx, yy = ctypes.c_ulong(), ctypes.c_int(), ctypes.c_int()
            w, h, b, dep = ctypes.c_uint(), ctypes.c_uint(), ctypes.c_uint(), ctypes.c_uint()
            x.XGetGeometry.argtypes = [ctypes.c_void_p, ctypes.c_ulong] + [ctypes.c_void_p] * 7
            x.XGetGeometry(d, drawable, ctypes.byref(root), ctypes.byref(xx), ctypes.byref(yy), ctypes.byref(w),
                           ctypes.byref(h), ctypes.byref(b), ctypes.byref(dep))
            rect = (0, 0, w.value, h.value)
        rx, ry, rw, rh = (int(v) for v in rect)
        img = x.XGetImage(d, drawable, rx, ry, rw, rh, 0xFFFFFFFF, 2)  # AllPlanes, ZPixmap
        if not img:
            raise RuntimeError("XGetImage failed")
        im = img.contents
        if im.bits_per_pixel != 32:
            x.XDestroyImage(img)
            raise RuntimeError(f"unexpected {im.bits_per_pixel} bits per pixel")
        buf = ctypes.string_at(im.data, im.bytes_per_line * im.height)
        arr = np.frombuffer(buf, np.uint8).reshape(im.height, im.bytes_per_line // 4, 4)[:, :im.width]
        x.XDestroyImage(img)
        return arr[:, :, [2, 1, 0]].copy()  # BGRX in memory → RGB
    finally:
        x.XCloseDisplay(d)


def xdotool(display: str, *args, timeout: float = 20.0) -> str:
    exe = shutil.which("xdotool")
    if exe is None:
        raise RuntimeError("xdotool is not installed: `bash setup.sh --test` installs it")
    r = subprocess.run([exe, *map(str, args)], env=dict(os.environ, DISPLAY=display), capture_output=True,
                       text=True, timeout=timeout)
    if r.returncode != 0:
        raise RuntimeError(f"xdotool {' '.join(map(str, args))}: {r.stderr.strip()}")
    return r.stdout


def start_xvfb(screen: str = "1400x900x24", timeout: float = 20.0) -> tuple[str, subprocess.Popen]:
    """A virtual X display: (DISPLAY name, the Xvfb process) once a client can open it."""
    exe = shutil.which("Xvfb")
    if exe is None:
        raise RuntimeError("Xvfb is not installed: `bash setup.sh --test` installs it")
    n = 150 + os.getpid() % 500
    while os.path.exists(f"/tmp/.X{n}-lock") or os.path.exists(f"/tmp/.X11-unix/X{n}"):
        n += 1
    display = f":{n}"
    proc = subprocess.Popen([exe, display, "-screen", "0", screen, "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    x = _x11()
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        d = x.XOpenDisplay(display.encode())
        if d:
            x.XCloseDisplay(d)
            return display, proc
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    proc.kill()
    raise RuntimeError(f"Xvfb {display} did not start")


class StudioRun:
    def __init__(self, display: str, folder, *args, size: str = "1280x720", fps: float = 30.0,
                 start_timeout: float = 120.0) -> None:
        self.display = display
        self.folder = Path(folder)
        self.out = self.folder / "out"
        self.status_path = self.folder / "status.json"
        env = dict(os.environ, DISPLAY=display)
        env.pop("ANIMESH_HEADLESS", None)
        env.pop("ANIMESH_DEBUG", None)
        self.stderr_path = self.folder / "studio-stderr.txt"
        self._stderr = open(self.stderr_path, "w")
        cmd = [sys.executable, "-m", "animesh.app.cli", "studio", *map(str, args), "--out", str(self.out),
               "--status", str(self.status_path), "--size", size, "--fps", str(fps)]
        self.proc = subprocess.Popen(cmd, env=env, cwd=str(self.folder), stdout=self._stderr,
                                     stderr=subprocess.STDOUT)
        self.wait(lambda s: s["frame"] >= 3, start_timeout, "the studio's first frames")
        self.wid = int(xdotool(display, "search", "--sync", "--name", "animesh studio").split()[0])
        xdotool(display, "windowfocus", "--sync", self.wid)
        geo = xdotool(display, "getwindowgeometry", self.wid)
        pos = geo.split("Position:")[1].split()[0]
        self.origin = tuple(int(v) for v in pos.split(","))

    # ---- what it shows -------------------------------------------------------------------
    def status(self) -> dict | None:
        try:
            return json.loads(self.status_path.read_text())
        except (OSError, ValueError):
            return None

    def entries(self) -> list[dict]:
        try:
            return json.loads((self.out / "session-log.json").read_text())["entries"]
        except (OSError, ValueError, KeyError):
            return []

    def log(self) -> dict:
        return json.loads((self.out / "session-log.json").read_text())

    def output(self) -> str:
        self._stderr.flush()
        return self.stderr_path.read_text()

    def wait(self, pred, timeout: float = 60.0, what: str = "") -> dict:
        deadline = time.monotonic() + timeout
        last = None
        while True:
            s = self.status()
            if s is not None:
                last = s
                try:
                    if pred(s):
                        return s
                except (KeyError, IndexError, TypeError):
                    pass
            if self.proc.poll() is not None:
                raise AssertionError(f"the studio exited ({self.proc.returncode}) waiting for {what}:\n"
                                     f"{self.output()[-3000:]}")
            if time.monotonic() > deadline:
                brief = {k: last.get(k) for k in ("frame", "tick", "message", "tool", "recording", "takes", "dialog")} \
                    if last else None
                raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}; last status {brief}")
            time.sleep(0.1)

    def wait_entry(self, do: str, pred=lambda e: True, timeout: float = 60.0, after: int = 0) -> dict:
        """The first log entry (from index ``after``) of command ``do`` that ``pred`` accepts."""
        deadline = time.monotonic() + timeout
        while True:
            for e in self.entries()[after:]:
                if e.get("do") == do and pred(e):
                    return e
            if self.proc.poll() is not None:
                raise AssertionError(f"the studio exited waiting for {do}:\n{self.output()[-3000:]}")
            if time.monotonic() > deadline:
                raise AssertionError(f"no {do} entry within {timeout:.0f} s; entries: "
                                     f"{[(e['do'], e.get('ok'), e.get('error')) for e in self.entries()[-8:]]}")
            time.sleep(0.1)

    def frames_pass(self, n: int = 3, timeout: float = 30.0) -> dict:
        f0 = (self.status() or {}).get("frame", 0)
        return self.wait(lambda s: s["frame"] >= f0 + n, timeout, f"{n} more frames")

    def screenshot(self):
        s = self.status()
        w, h = s["window"]
        return screenshot(self.display, rect=(self.origin[0], self.origin[1], w, h))

    # ---- real input --------------------------------------------------------------------
    def move(self, x: float, y: float) -> None:
        xdotool(self.display, "mousemove", int(round(self.origin[0] + x)), int(round(self.origin[1] + y)))

    def click(self, x: float, y: float, button: int = 1, settle: bool = True) -> None:
        """Move there, let a frame see the pointer there (ImGui hovers before it clicks), click,
        and (``settle``) let two frames handle it."""
        self.move(x, y)
        self.frames_pass(2)
        xdotool(self.display, "click", button)
        if settle:
            self.frames_pass(2)

    def widget(self, wid: str, timeout: float = 30.0) -> list[float]:
        """Where widget ``wid`` is, once it stays put for a few frames (a popup that appears
        sizes itself and moves in its first frames)."""
        deadline = time.monotonic() + timeout
        last = None
        while True:
            s = self.wait(lambda s: wid in s["widgets"], timeout, f"widget {wid}")
            rect = s["widgets"][wid]
            if rect == last:
                return rect
            last = rect
            if time.monotonic() > deadline:
                raise AssertionError(f"widget {wid} kept moving")
            self.frames_pass(2)

    def click_widget(self, wid: str, settle: bool = True) -> None:
        x0, y0, x1, y1 = self.widget(wid)
        self.click((x0 + x1) / 2, (y0 + y1) / 2, settle=settle)

    def drag(self, x0: float, y0: float, x1: float, y1: float, button: int = 1, steps: int = 10,
             modifier: str | None = None) -> None:
        self.move(x0, y0)
        self.frames_pass(2)
        if modifier:
            xdotool(self.display, "keydown", modifier)
        xdotool(self.display, "mousedown", button)
        self.frames_pass(1)
        for i in range(1, steps + 1):
            t = i / steps
            self.move(x0 + (x1 - x0) * t, y0 + (y1 - y0) * t)
            time.sleep(0.02)
        self.frames_pass(2)
        xdotool(self.display, "mouseup", button)
        if modifier:
            xdotool(self.display, "keyup", modifier)
        self.frames_pass(2)

    def key(self, *keys: str, settle: bool = True) -> None:
        """Type each key; (``settle``) let a frame handle each."""
        for k in keys:
            xdotool(self.display, "key", "--clearmodifiers", k)
            if settle:
                self.frames_pass(1)

    def hold(self, k: str, seconds: float) -> None:
        xdotool(self.display, "keydown", k)
        time.sleep(seconds)
        xdotool(self.display, "keyup", k)
        self.frames_pass(2)

    def type(self, text: str) -> None:
        xdotool(self.display, "type", "--delay", "15", text)
        self.frames_pass(2)

    def joint_xy(self, name: str) -> tuple[float, float]:
        s = self.status()
        return tuple(s["joints_screen"][s["joints"].index(name)])

    def bone_point(self, name: str, at: float = 0.5) -> tuple[float, float]:
        s = self.status()
        j = s["joints"].index(name)
        p = s["parents"][j]
        a, b = s["joints_screen"][p], s["joints_screen"][j]
        return a[0] + (b[0] - a[0]) * at, a[1] + (b[1] - a[1]) * at

    # ---- the steps of the paper's loop, as a person does them -------------------------------
    def record_pass(self, seconds: float) -> dict:
        """R, ``seconds`` of session time once recording (after any count-in), R; the status
        with the new take."""
        n = len(self.status()["takes"])
        self.key("r")
        s = self.wait(lambda s: s["recording"], 60, "recording to start")
        t0 = s["time"]
        self.wait(lambda s: s["time"] >= t0 + seconds, 60 + 3 * seconds, f"{seconds} s of recording")
        self.key("r")
        return self.wait(lambda s: len(s["takes"]) == n + 1, 60, "the take")

    def select_another_part(self, tries: int = 5) -> dict:
        """M, then click (in the list, whose rows hold still under the pointer) the first
        candidate that can be bound and shares no joint with the takes so far, then Select.
        When the live ranking drops the clicked candidate (before the click lands, the studio
        says so; after it, the cursor moves on to another), match again and pick again, as a
        person would. Returns the select entry."""
        taken = {n for ln in self.status()["takes"] for n in ln["joints"]}
        for attempt in range(tries):
            n = len(self.entries())
            self.key("m")
            self.wait_entry("match", after=n)
            self.wait(lambda s: s["matching"]["active"] and s["matching"]["candidates"], 60, "candidates")
            x0, y0, x1, y1 = self.widget("candidate_0")
            self.move((x0 + x1) / 2, (y0 + y1) / 2)
            s = self.frames_pass(3)
            k = next((k for k, c in enumerate(s["matching"]["shown"])
                      if c["bindable"] and not {n for t in c["targets"] for n in t[1:]} & taken), None)
            if k is None:
                raise AssertionError(f"no candidate away from {sorted(taken)[:4]}")
            want = s["matching"]["shown"][k]["key"]
            self.click_widget(f"candidate_{k}")
            try:
                s = self.wait(lambda s: s["matching"]["current"] == want or s["message"] == STALE_CANDIDATE
                              or all(c["key"] != want for c in s["matching"]["candidates"]), 30,
                              f"candidate {k} under the cursor")
            except AssertionError:
                continue  # the click went unseen (a slow frame on a busy machine): match and click again
            if s["matching"]["current"] == want:
                break
        else:
            raise AssertionError(f"the ranking dropped the clicked candidate {tries} times")
        n = len(self.entries())
        self.click_widget("select")
        return self.wait_entry("select", after=n)

    def save_as(self, path: str, keys: str = "ctrl+s", kind: str = "save") -> dict:
        """Open the save (or export) dialog with its key, type ``path``, Enter; the entry."""
        self.key(keys)
        self.wait(lambda s: s["dialog"] == kind, 30, f"the {kind} dialog")
        self.key("ctrl+a", "BackSpace")
        self.type(path)
        n = len(self.entries())
        self.key("Return")
        e = self.wait_entry("export" if kind == "export" else "save", after=n)
        self.wait(lambda s: s["dialog"] is None or s["dialog_error"], 30, "the dialog to close")
        return e

    def open_file(self, path: str) -> dict:
        self.key("ctrl+o")
        self.wait(lambda s: s["dialog"] == "open", 30, "the open dialog")
        self.key("ctrl+a", "BackSpace")
        self.type(path)
        n = len(self.entries())
        self.key("Return")
        return self.wait_entry("load", after=n)

    def close(self, timeout: float = 30.0) -> int | None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self._stderr.close()
        return self.proc.returncode
