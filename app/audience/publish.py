"""What a studio, a kiosk or a realtime session hands the audience server, once per frame.

:class:`Audience` owns the server. ``publish(session, camera=None, performer=None)`` after a
frame's ticks: when the session's character is another object than the one last sent (an
edit, an undo, a new load: characters are never changed in place) the new one is encoded as
GLB on a helper thread and sent to every page; then the joints' skinning matrices of the pose
being shown go out as one frame message. The engine's cost is the matrices (J × 48 bytes) and
a header copied into memory shared with the server's own process (app.audience.process): no
vertex leaves the process after the GLB, and no page's traffic runs under the engine's GIL.
"""
from __future__ import annotations

import logging
import math
import threading
import time

import numpy as np

from animesh.app.audience.protocol import frame_message, parse_listen
from animesh.app.audience.process import ServerProcess
from animesh.engine.errors import UserError
from animesh.scenes.gltf_export import glb_bytes, glb_document
from animesh.systems.fk import skin_matrices

log = logging.getLogger("animesh.audience")
STATS_EVERY = 1.0   # seconds between the server's figures copied into the session's telemetry


def character_glb(character) -> bytes:
    """The character in its rest pose as GLB bytes (scenes.gltf_export, no animation)."""
    doc, binary = glb_document(character, None, name=character.name)
    return glb_bytes(doc, binary)


def audience_listen(text: str) -> tuple[str, int]:
    """argparse type of ``--audience [HOST:]PORT``: a bad value is one line, exit 2."""
    import argparse

    try:
        return parse_listen(text)
    except UserError as e:
        raise argparse.ArgumentTypeError(str(e).removeprefix(f"--audience {text!r}: ")) from None


def scene_camera(character):
    """The camera a character's scene names (meta ``show_camera`` or ``camera``: eye, target,
    up, fov_deg) as (eye, target, up, fov_deg), or None (the page frames it and orbits)."""
    if character is None:
        return None
    cam = character.meta.get("show_camera", character.meta.get("camera", {}))
    if "eye" not in cam or "target" not in cam:
        return None
    return cam["eye"], cam["target"], cam.get("up", (0.0, 1.0, 0.0)), float(cam.get("fov_deg", 35.0))


class FollowCamera:
    """The camera of a realtime session: the scene's own (:func:`scene_camera`) or, where it
    names none, the character framed as it first shows (the box of its joints, from the front
    and a little above, as the page frames a character); either carried along by the root's
    travel since, so a character that walks stays in view. ``fov_deg`` the framing's vertical
    field of view; ``margin`` how much wider than the joints' box (the skin reaches past them)."""

    def __init__(self, fov_deg: float = 35.0, margin: float = 1.3) -> None:
        self.fov_deg, self.margin = float(fov_deg), float(margin)
        self._character = None
        self._base = self._root = None

    def __call__(self, session):
        """(eye, target, up, fov_deg) for the pose ``session`` shows now, or None before it
        has a character."""
        ch = session.character
        if ch is None or session.ce is None:
            return None
        joints = session.world.table("joints")
        pos = np.asarray(joints.columns["display_pos"][joints.rows(session.ce)], np.float64)
        root = pos[int(ch.skeleton.roots()[0])]
        if ch is not self._character:
            self._character, self._root = ch, root.copy()
            self._base = scene_camera(ch) or self._framing(pos)
        eye, target, up, fov = self._base
        travel = root - self._root
        return tuple(np.add(eye, travel)), tuple(np.add(target, travel)), tuple(up), float(fov)

    def _framing(self, pos: np.ndarray) -> tuple:
        lo, hi = pos.min(axis=0), pos.max(axis=0)
        centre = 0.5 * (lo + hi)
        r = max(0.5 * float(np.linalg.norm(hi - lo)) * self.margin, 1e-3)
        d = r / math.sin(math.radians(self.fov_deg) / 2)
        return centre + np.array([0.0, 0.3 * r, d]), centre, (0.0, 1.0, 0.0), self.fov_deg


def kiosk_view(director, stages) -> tuple:
    """(session, camera, performer) of what a kiosk's audience sees: the creature the first
    performer drives, with their colour, else the first creature; its scene's camera."""
    perf = next(iter(getattr(director, "performers", {}).values()), None)
    session = (perf.stage if perf is not None else stages[0]).session
    return session, scene_camera(session.character), (None if perf is None else (perf.id, perf.colour))


def source_performer(session, colour) -> tuple | None:
    """(name, colour) of the performer a studio shows: the source driving the session's
    character, in ``colour`` (r, g, b 0..255: the colour the studio draws them in); None
    without a source."""
    src = session.source
    return None if src is None else (src.name, colour)


def hex_colour(rgb) -> str | None:
    if rgb is None:
        return None
    return "#" + "".join(f"{int(v):02x}" for v in rgb[:3])


def caption_of(session, performer: tuple | None = None) -> dict:
    """The caption's fields: the character, the take being recorded (or the newest take), the
    performer's name and colour ("#rrggbb") when the caller knows them."""
    ch = session.character
    take = None
    if ch is not None:
        if session.recording:
            take = f"recording take {len(ch.takes) + 1}"
        elif ch.takes:
            take = ch.takes[-1].name
    name, colour = performer if performer is not None else (None, None)
    return {"character": ch.name if ch is not None else None, "take": take, "performer": name,
            "colour": hex_colour(colour) if not isinstance(colour, str) else colour}


class Audience:
    """``Audience(listen)`` (``"[HOST:]PORT"`` or (host, port)) starts the server in its own
    process; ``close()`` stops it (it also ends by itself when this process ends). A restarted
    session makes a new one on the same port."""

    def __init__(self, listen, max_fps: float = 60.0) -> None:
        host, port = parse_listen(listen) if isinstance(listen, str) else listen
        self.server = ServerProcess(host, port, max_fps=max_fps)
        try:
            self.host, self.port = self.server.start()
        except OSError as e:
            raise UserError(f"--audience {host}:{port}: cannot listen there: {e.strerror or e}") from None
        self.generation = 0
        self._character = None
        self._caption: dict | None = None
        self._last_stats = 0.0
        self._encoder: threading.Thread | None = None
        log.info("audience: the performance is at %s", self.server.url)

    @property
    def url(self) -> str:
        return self.server.url

    @property
    def server_pid(self) -> int | None:
        """The server process's id (None once closed)."""
        return self.server.pid

    def character_changed(self, character) -> None:
        """Send ``character`` to every page (encoded on a helper thread: never in the frame)."""
        self._character = character
        self.generation += 1
        gen = self.generation
        if character is None or character.skin is None:
            return

        def encode() -> None:
            try:
                self.server.set_character(gen, character_glb(character))
            except Exception as e:  # a character the writer refuses: the pages keep the last one
                log.warning("audience: cannot send %s: %s", character.name, f"{type(e).__name__}: {e}".splitlines()[0])

        self._encoder = threading.Thread(target=encode, name="animesh-audience-glb", daemon=True)
        self._encoder.start()

    def publish(self, session, camera=None, performer: tuple | None = None) -> None:
        """After a frame: the pose ``session`` shows now (its display pose), the camera the
        window shows (an engine Camera or (eye, target, up, fov_deg); None: the page orbits),
        ``performer`` (name, colour) for the caption."""
        ch = session.character
        if ch is not self._character:
            self.character_changed(ch)
        caption = caption_of(session, performer)
        if caption != self._caption:
            self._caption = caption
            self.server.set_caption(caption)
        if ch is None or session.ce is None or ch.skin is None:
            return
        joints = session.world.table("joints")
        rows = joints.rows(session.ce)
        c = joints.columns
        mats = skin_matrices(c["display_pos"][rows], c["display_rot"][rows], c["inverse_bind"][rows])
        if camera is not None and hasattr(camera, "eye"):
            camera = (camera.eye, camera.target, camera.up, camera.fov_deg)
        self.server.publish_frame(self.generation, frame_message(self.generation, session.next_tick,
                                                                  session.time, mats, camera))
        now = time.monotonic()
        if now - self._last_stats >= STATS_EVERY:
            self._last_stats = now
            tel = session.world.resource("telemetry")
            if tel is not None:
                st = self.server.stats()
                for k in ("clients", "frame_bytes_per_client_per_s", "frames_skipped", "bad_requests",
                          "closed_sent_data", "closed_too_big", "disconnects"):
                    tel.counters["audience_" + k] = int(st.get(k, 0))

    def stats(self) -> dict:
        return self.server.stats()

    def close(self) -> None:
        self.server.stop()
