"""The pictures of the studio (docs/studio.md): ``docs/img/studio.png`` (the window with every
panel), ``docs/img/studio.gif`` (the paper's loop on the Fox: open, stream, match, select,
record, cut, a second pass on another part, save, export) and ``docs/img/studio-panels.png``
(the squid with a take, a cut and a copy: the Outliner and the History tabs open, the copy
selected and tinted beside its original), made by driving ``animesh studio`` on a virtual X
display with real input (xdotool) and reading back what the X server shows.

    python -m animesh.benchmarks.make_studio_picture [--fox tests/data/gltf/Fox.glb] [--out docs/img] [--only panels]
"""
from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from PIL import Image

from animesh.app.gif import write_gif, write_png
from animesh.benchmarks.xdrive import StudioRun, screenshot, start_xvfb

REPO = Path(__file__).resolve().parents[1]
GIF_WIDTH = 512
GIF_FPS = 3.0


class Recorder:
    """Screenshots of the studio's window every 1/GIF_FPS s on a thread, scaled down."""

    def __init__(self, run: StudioRun) -> None:
        self.run, self.frames, self._stop = run, [], False
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self) -> None:
        while not self._stop:
            t0 = time.monotonic()
            s = self.run.status()
            if s is not None:
                w, h = s["window"]
                img = screenshot(self.run.display, rect=(self.run.origin[0], self.run.origin[1], w, h))
                small = Image.fromarray(img).resize((GIF_WIDTH, int(GIF_WIDTH * h / w)), Image.LANCZOS)
                self.frames.append(np.asarray(small))
            time.sleep(max(1.0 / GIF_FPS - (time.monotonic() - t0), 0.0))

    def __enter__(self) -> "Recorder":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop = True
        self._thread.join()


def make(fox: str, out: str) -> dict:
    display, xvfb = start_xvfb("1400x900x24")
    work = tempfile.mkdtemp(prefix="studio-picture-")
    try:
        r = StudioRun(display, work, "--count-in", "1", size="1280x720", fps=30)
        try:
            with Recorder(r) as rec:
                if not r.open_file(os.path.abspath(fox))["ok"]:
                    raise RuntimeError(r.status()["message"])
                time.sleep(0.8)
                r.click_widget("connect_stream")
                time.sleep(1.0)
                r.key("m")
                r.wait(lambda s: s["matching"]["candidates"], 60, "candidates")
                time.sleep(1.5)
                r.key("Next")
                time.sleep(1.0)
                n = len(r.entries())
                r.key("p", "Return")
                if not r.wait_entry("select", after=n)["ok"]:
                    raise RuntimeError(r.status()["message"])
                r.key("Home")
                r.record_pass(3.0)
                time.sleep(0.5)
                r.key("c")
                r.click(*r.bone_point("b_Tail02_013", 0.5))
                time.sleep(1.0)
                r.key("q")
                if not r.select_another_part()["ok"]:
                    raise RuntimeError(r.status()["message"])
                r.key("Home")  # the second pass over the first: take 1 plays while take 2 records
                r.record_pass(3.0)
                r.key("m")
                r.wait(lambda s: s["matching"]["candidates"], 60, "candidates")
                time.sleep(1.0)
                still = r.screenshot()
                r.key("x")
                r.key("Home")
                time.sleep(2.0)
                r.save_as(os.path.join(work, "fox.animesh"))
                r.save_as(os.path.join(work, "fox.glb"), keys="ctrl+e", kind="export")
                time.sleep(1.0)
            r.key("ctrl+q", settle=False)
            r.proc.wait(60)
        finally:
            r.close()
    finally:
        xvfb.terminate()
        xvfb.wait(10)
    os.makedirs(out, exist_ok=True)
    png = write_png(os.path.join(out, "studio.png"), still)
    gif = write_gif(os.path.join(out, "studio.gif"), rec.frames, fps=GIF_FPS, colors=128)
    return {"png": str(png), "gif": str(gif), "gif_frames": len(rec.frames), "gif_bytes": os.path.getsize(gif)}


def make_panels(out: str) -> dict:
    """The squid after a take, a cut and a copy, with the Outliner and the History shown."""
    display, xvfb = start_xvfb("1400x900x24")
    work = tempfile.mkdtemp(prefix="studio-panels-")
    try:
        r = StudioRun(display, work, "squid", "--stream", "walk", "--count-in", "0", size="1280x720", fps=30)
        try:
            r.key("m")
            r.wait(lambda s: s["matching"]["candidates"], 60, "candidates")
            n = len(r.entries())
            r.key("Return")
            if not r.wait_entry("select", after=n)["ok"]:
                raise RuntimeError(r.status()["message"])
            r.record_pass(1.5)
            r.key("x", "c")
            r.click(*r.bone_point("tentacle1_6", 0.5))
            r.wait_entry("edit", lambda e: e.get("op") == "cut")
            r.key("q")
            r.click(*r.bone_point("arm1_4", 0.5))
            r.wait(lambda s: s["selected_joint"] == "arm1_4", 30, "arm1_4 selected")
            r.key("ctrl+c")
            r.wait(lambda s: s["selected_joint"] == "copy_arm1_4", 30, "the copy")
            r.key("f", "k")  # everything in view; the skeleton off: the selected copy's tint shows on the mesh
            r.click_widget("tab_outliner")
            r.click_widget("tab_history")
            vx, vy, vw, vh = r.status()["viewport"]
            r.move(vx + vw - 10, vy + vh - 10)  # the pointer out of the way
            r.frames_pass(5)
            still = r.screenshot()
        finally:
            r.close()
    finally:
        xvfb.terminate()
        xvfb.wait(10)
    os.makedirs(out, exist_ok=True)
    return {"panels_png": str(write_png(os.path.join(out, "studio-panels.png"), still))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fox", default=str(REPO / "tests" / "data" / "gltf" / "Fox.glb"))
    p.add_argument("--out", default=str(REPO / "docs" / "img"))
    p.add_argument("--only", choices=("loop", "panels"), help="make only the loop's pictures or the panels' one")
    a = p.parse_args()
    done = {}
    if a.only in (None, "panels"):
        done.update(make_panels(a.out))
    if a.only in (None, "loop"):
        done.update(make(a.fox, a.out))
    print(done)


if __name__ == "__main__":
    main()
