"""Render: a shaded skinned mesh with its skeleton drawn over it.

Three backends, picked once per Renderer and reported in ``Renderer.backend``:

- ``"window"``: a pyglet window's OpenGL 3.3 core context (a display exists);
- ``"egl"``: pyglet's headless EGL context (no display, or ``headless=True``);
- ``"software"``: a pure-numpy z-buffer rasterizer, used when no GL context can be made
  (``why_not`` says why), so a demo GIF is still produced.

The GL paths draw into an offscreen multisampled framebuffer and read it back with
glReadPixels; vertex buffers are allocated once and refreshed with glBufferSubData.
pyglet windows are imported lazily, only by a Renderer that makes a context: importing this
module imports no pyglet.
"""
from __future__ import annotations

import ctypes
import os
import sys
import warnings
from dataclasses import dataclass

import numpy as np

from engine.errors import UserError

from . import render_shaders as rs


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    n = np.linalg.norm(v)
    if not np.isfinite(n) or n < 1e-12:
        raise UserError(f"camera vector {v.tolist()} has no direction")
    return v / n


@dataclass
class Camera:
    """A perspective camera. eye, target, up : (3,) float64 world points/vector; fov_deg :
    vertical field of view; aspect : width / height used by :meth:`project` without a size;
    near, far : clip distances (None: 1/50 and 50x the eye-target distance).
    ``up`` is re-orthogonalised against the view direction on construction."""

    eye: np.ndarray
    target: np.ndarray
    up: np.ndarray = (0.0, 1.0, 0.0)  # type: ignore[assignment]
    fov_deg: float = 35.0
    aspect: float = 4.0 / 3.0
    near: float | None = None
    far: float | None = None

    def __post_init__(self) -> None:
        self.eye = np.asarray(self.eye, dtype=np.float64).reshape(3)
        self.target = np.asarray(self.target, dtype=np.float64).reshape(3)
        fwd = _unit(self.target - self.eye)
        up = _unit(self.up)
        up = up - fwd * (up @ fwd)
        if np.linalg.norm(up) < 1e-6:
            # Looking straight along up: any perpendicular will do, pick a stable one.
            alt = np.array([0.0, 0.0, 1.0]) if abs(fwd[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
            up = alt - fwd * (alt @ fwd)
        self.up = up / np.linalg.norm(up)
        if not (0.0 < self.fov_deg < 179.0):
            raise UserError(f"camera field of view {self.fov_deg} deg is outside (0, 179)")

    @property
    def view_direction(self) -> np.ndarray:
        """Unit (3,) float64 from eye towards target."""
        return _unit(self.target - self.eye)

    @property
    def right(self) -> np.ndarray:
        return np.cross(self.view_direction, self.up)

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(self.target - self.eye))

    @classmethod
    def framing(cls, points, view_dir=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0), fov_deg: float = 35.0,
                aspect: float = 4.0 / 3.0, margin: float = 1.12) -> "Camera":
        """A camera looking along ``view_dir`` at the bounding box of points (N, 3), moved back
        just far enough that all eight box corners fit the frustum with ``margin`` to spare."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts) == 0:
            raise UserError("cannot frame an empty set of points")
        lo, hi = pts.min(0), pts.max(0)
        centre = 0.5 * (lo + hi)
        probe = cls(eye=centre - _unit(view_dir), target=centre, up=up, fov_deg=fov_deg, aspect=aspect)
        fwd, upv, right = probe.view_direction, probe.up, probe.right
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])]) - centre
        ty = np.tan(np.radians(fov_deg) / 2) / margin
        tx = ty * aspect
        # A corner at (x, y, z) in camera axes fits when |x| <= tx (d + z): solve for d.
        cz = corners @ fwd
        d = max(np.max(np.abs(corners @ right) / tx - cz), np.max(np.abs(corners @ upv) / ty - cz))
        radius = 0.5 * float(np.linalg.norm(hi - lo))
        d = max(float(d), 1e-3, radius * 1e-3)
        return cls(eye=centre - fwd * d, target=centre, up=upv, fov_deg=fov_deg, aspect=aspect,
                   near=max(d - 2.0 * radius, d * 0.02), far=d + 2.0 * radius + d)

    def orbit(self, yaw_deg: float, pitch_deg: float = 0.0) -> "Camera":
        """A copy turned around the target: yaw about ``up``, then pitch about ``right``."""
        from scipy.spatial.transform import Rotation
        r = Rotation.from_rotvec(np.radians(yaw_deg) * self.up) * \
            Rotation.from_rotvec(np.radians(pitch_deg) * self.right)
        off = r.apply(self.eye - self.target)
        return Camera(eye=self.target + off, target=self.target.copy(), up=r.apply(self.up),
                      fov_deg=self.fov_deg, aspect=self.aspect, near=self.near, far=self.far)

    def view_matrix(self) -> np.ndarray:
        """(4, 4) float64 world -> camera (camera looks down its -z)."""
        f, u, r = self.view_direction, self.up, self.right
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = r, u, -f
        m[:3, 3] = -m[:3, :3] @ self.eye
        return m

    def clip_range(self) -> tuple[float, float]:
        d = self.distance
        return (self.near if self.near is not None else d / 50.0,
                self.far if self.far is not None else d * 50.0)

    def projection_matrix(self, aspect: float | None = None) -> np.ndarray:
        """(4, 4) float64 OpenGL perspective (NDC z in [-1, 1])."""
        a = self.aspect if aspect is None else float(aspect)
        n, f = self.clip_range()
        t = 1.0 / np.tan(np.radians(self.fov_deg) / 2)
        m = np.zeros((4, 4))
        m[0, 0], m[1, 1] = t / a, t
        m[2, 2], m[2, 3] = (f + n) / (n - f), 2 * f * n / (n - f)
        m[3, 2] = -1.0
        return m

    def clip(self, points, aspect: float | None = None) -> np.ndarray:
        """Homogeneous clip coordinates (N, 4) float64 of points (N, 3)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        vp = self.projection_matrix(aspect) @ self.view_matrix()
        return np.c_[p, np.ones(len(p))] @ vp.T

    def project(self, points, width: int | None = None, height: int | None = None,
                return_depth: bool = False):
        """Screen positions (N, 2) float64 of points (N, 3).

        With ``width`` and ``height``: pixels, x right, y down (image column, row; pixel (i, j)
        is centred at (i + 0.5, j + 0.5)), aspect width/height. Without: normalised device
        coordinates x right, y up in [-1, 1] at this camera's ``aspect``. Points behind the eye
        come back as NaN. ``return_depth`` adds NDC z (N,) (nearer is smaller)."""
        aspect = width / height if (width and height) else None
        c = self.clip(points, aspect)
        w = c[:, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            ndc = c[:, :3] / np.where(w > 1e-12, w, np.nan)[:, None]
        xy = ndc[:, :2]
        if width and height:
            xy = np.stack([(xy[:, 0] + 1) * 0.5 * width, (1 - xy[:, 1]) * 0.5 * height], axis=1)
        return (xy, ndc[:, 2]) if return_depth else xy


def display_available() -> tuple[bool, str]:
    """Whether a window could open: (yes, reason when not). X is probed with XOpenDisplay so a
    stale DISPLAY does not count."""
    if os.environ.get("WAYLAND_DISPLAY") and not os.environ.get("DISPLAY"):
        return False, "WAYLAND_DISPLAY is set but pyglet needs X (DISPLAY unset)"
    if not os.environ.get("DISPLAY"):
        return False, "no display (DISPLAY is unset)"
    try:
        x11 = ctypes.CDLL("libX11.so.6")
        x11.XOpenDisplay.restype = ctypes.c_void_p
        x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
        h = x11.XOpenDisplay(None)
        if not h:
            return False, f"cannot open X display {os.environ['DISPLAY']!r}"
        x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
        x11.XCloseDisplay(h)
    except OSError as e:
        return False, f"libX11 not loadable ({e})"
    return True, ""


class _NoGL(RuntimeError):
    """A reason there is no GL context, worded for the user."""


def _want_headless(headless: bool | None) -> tuple[bool, str]:
    env = os.environ.get("ANIMESH_HEADLESS", "").strip().lower()
    if headless is None and env in ("1", "true", "yes"):
        headless = True
    ok, why = display_available()
    if headless is None:
        return (not ok), why
    if not headless and not ok:
        raise _NoGL(why)
    return headless, why


class Renderer:
    """Draws frames of a mesh and its skeleton to (H, W, 3) uint8 images.

    ``Renderer(width=480, height=360, headless=None)``: headless None picks a window when a
    display exists and EGL otherwise; True forces EGL (also env ``ANIMESH_HEADLESS=1``);
    False requires a display. ``software=True`` skips GL altogether. ``msaa`` samples per pixel.
    It never raises for a missing GL: ``available`` is False, ``why_not`` says why and
    :meth:`render` uses the software rasterizer."""

    def __init__(self, width: int = 480, height: int = 360, headless: bool | None = None,
                 software: bool = False, msaa: int = 4) -> None:
        if int(width) < 8 or int(height) < 8:
            raise UserError(f"render size {width}x{height} is too small (at least 8x8)")
        self.width, self.height = int(width), int(height)
        self.msaa = max(0, int(msaa))
        self.backend = "software"
        self.why_not = "software rendering requested" if software else ""
        self._window = None
        self._gl = None
        self._shown = False
        self._headless_request = headless
        if not software:
            try:
                self._gl = _GLState(self)
            except Exception as e:  # any failure to get GL means the software path, never a crash
                why = str(e) if isinstance(e, _NoGL) else f"{type(e).__name__}: {e}"
                self.why_not = (why.strip().splitlines() or [type(e).__name__])[0]
                self._gl = None
                self._close_window()

    @property
    def available(self) -> bool:
        """True when frames are drawn with OpenGL."""
        return self._gl is not None

    @property
    def window(self):
        """The pyglet window (hidden until :meth:`open_window`), or None."""
        return self._window

    def gl_info(self) -> dict:
        """{"backend", "renderer", "version", "vendor", "glsl"} or {"backend", "reason"}."""
        if self._gl is None:
            return {"backend": self.backend, "reason": self.why_not or "no OpenGL context"}
        return {"backend": self.backend, **self._gl.info}

    def render(self, vertices, normals, triangles, joint_positions=None, parents=None,
               camera: Camera | None = None, colors=None, highlight_joints=None,
               readback: bool = True, overlay_scale: float = 1.0) -> np.ndarray | None:
        """One frame as (H, W, 3) uint8 (row 0 at the top).

        vertices, normals : (V, 3) float32; triangles : (T, 3) int32; joint_positions : (J, 3)
        world; parents : (J,) int16, -1 for roots; camera : Camera (None: framed on the mesh);
        colors : (V, 3) or (3,) float in [0, 1] (None: the default mesh colour);
        highlight_joints : joint indices drawn larger in the highlight colour;
        overlay_scale : multiplies the skeleton's line widths and joint sizes.
        ``readback=False`` (GL only) skips glReadPixels and returns None, for :meth:`present`."""
        v, n, t, c, jp, par = self._validate(vertices, normals, triangles, colors, joint_positions, parents)
        if camera is None:
            camera = Camera.framing(v if len(v) else (jp if len(jp) else np.zeros((1, 3))))
        sj, vis = self._project_joints(jp, camera)
        prims = rs.overlay_primitives(sj, vis, par, highlight_joints, overlay_scale)
        if self._gl is not None:
            try:
                return self._gl.draw(v, n, t, c, camera, prims, readback)
            except Exception as e:
                self.why_not = f"GL rendering failed, using software: {type(e).__name__}: {e}".splitlines()[0]
                warnings.warn(self.why_not, RuntimeWarning, stacklevel=2)
                self.close()
        return rs.software_frame(self.width, self.height, v, n, t, c, camera, prims)

    def _validate(self, vertices, normals, triangles, colors, joint_positions, parents):
        v = np.ascontiguousarray(vertices, dtype=np.float32)
        n = np.ascontiguousarray(normals, dtype=np.float32)
        t = np.ascontiguousarray(triangles, dtype=np.int32)
        if v.ndim != 2 or v.shape[1] != 3 or n.shape != v.shape:
            raise UserError(f"render: vertices {v.shape} and normals {n.shape} must both be (V, 3)")
        if t.ndim != 2 or t.shape[1] != 3:
            raise UserError(f"render: triangles have shape {t.shape}, expected (T, 3)")
        if t.size and (t.min() < 0 or t.max() >= len(v)):
            raise UserError(f"render: triangle index {int(t.max())} out of range for {len(v)} vertices")
        c = None
        if colors is not None:
            c = np.ascontiguousarray(colors, dtype=np.float32)
            if c.shape == (3,):
                c = np.broadcast_to(c, v.shape)
            if c.shape != v.shape:
                raise UserError(f"render: colors have shape {c.shape}, expected (V, 3) or (3,)")
        jp = np.zeros((0, 3)) if joint_positions is None else np.asarray(joint_positions, np.float64).reshape(-1, 3)
        par = np.full(len(jp), -1, np.int16) if parents is None else np.asarray(parents, np.int64).reshape(-1)
        if len(par) != len(jp) or (len(par) and (par.max() >= len(jp) or par.min() < -1)):
            raise UserError(f"render: parents {par.shape} do not match {len(jp)} joint positions")
        return v, n, t, c, jp, par

    def _project_joints(self, jp, camera):
        if len(jp) == 0:
            return np.zeros((0, 2)), np.zeros(0, bool)
        sj = camera.project(jp, self.width, self.height)
        vis = np.all(np.isfinite(sj), axis=1)
        return np.nan_to_num(sj), vis

    # ---- window path -------------------------------------------------------------------
    def open_window(self, title: str = "animesh") -> bool:
        """Show the window (backend "window" only). Returns False, with nothing opened, on the
        egl and software backends."""
        if self.backend != "window" or self._window is None:
            return False
        self._window.set_caption(title)
        self._window.set_visible(True)
        self._shown = True
        return True

    def present(self) -> None:
        """Show the last rendered frame in the window and handle pending window events."""
        if self._window is None or not self._shown:
            return
        self._gl.blit_to_window(self._window)
        self._window.flip()
        self._window.dispatch_events()

    @property
    def has_exit(self) -> bool:
        """True once the user closed the window (or pressed Escape)."""
        return bool(self._window is not None and self._shown and self._window.has_exit)

    def close(self) -> None:
        self._gl = None
        self._close_window()
        self.backend = "software"

    def _close_window(self) -> None:
        if self._window is not None:
            try:
                self._window.close()
            except Exception:
                pass
            self._window = None

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _GLState:
    """The OpenGL objects of one Renderer: context, programs, buffers, framebuffers."""

    def __init__(self, owner: Renderer) -> None:
        headless, _ = _want_headless(owner._headless_request)
        if "pyglet.window" in sys.modules:
            import pyglet
            # pyglet fixes headless/windowed when pyglet.window is first imported.
            if pyglet.options["headless"] != headless:
                if not headless:
                    raise _NoGL("pyglet was already imported in headless mode; cannot open a window")
                if not display_available()[0]:
                    raise _NoGL("pyglet was already imported for a display, and there is none")
                headless = False
        else:
            import pyglet
            pyglet.options["headless"] = headless
            pyglet.options["shadow_window"] = False
        import pyglet.window
        from pyglet import gl
        self.gl = gl
        self.w, self.h, self.msaa = owner.width, owner.height, owner.msaa
        config = gl.Config(major_version=3, minor_version=3, forward_compatible=True,
                           depth_size=24, double_buffer=not headless)
        win = pyglet.window.Window(width=self.w, height=self.h, visible=False, config=config,
                                   caption="animesh", resizable=not headless)
        owner._window = win
        owner.backend = "egl" if headless else "window"
        win.switch_to()
        self.window = win
        self.info = {k: self._string(e) for k, e in (("renderer", gl.GL_RENDERER), ("version", gl.GL_VERSION),
                     ("vendor", gl.GL_VENDOR), ("glsl", gl.GL_SHADING_LANGUAGE_VERSION))}
        if not headless:
            self.info["display"] = os.environ.get("DISPLAY", "")
        from pyglet.graphics.shader import Shader, ShaderProgram

        def program(vs, fs):
            return ShaderProgram(Shader(vs, "vertex"), Shader(fs, "fragment"))
        self.mesh_prog = program(rs.MESH_VS, rs.MESH_FS)
        self.bg_prog = program(rs.BG_VS, rs.BG_FS)
        self.ov_prog = program(rs.OVERLAY_VS, rs.OVERLAY_FS)
        self.mesh_vao, self.empty_vao, self.ov_vao = (self._gen(gl.glGenVertexArrays) for _ in range(3))
        self.vbo_pos, self.vbo_nrm, self.vbo_col, self.ebo, self.vbo_ov = (
            self._gen(gl.glGenBuffers) for _ in range(5))
        self.capacity: dict[int, int] = {}
        self.tri_cache: np.ndarray | None = None
        self.col_cache: np.ndarray | None = None
        self.n_tri = 0
        self._make_framebuffers()
        self.pixels = np.empty((self.h, self.w, 3), np.uint8)
        err = gl.glGetError()
        if err:
            raise RuntimeError(f"OpenGL error 0x{err:x} while setting up")

    @staticmethod
    def _string(enum) -> str:
        from pyglet import gl
        return ctypes.cast(gl.glGetString(enum), ctypes.c_char_p).value.decode(errors="replace")

    @staticmethod
    def _gen(fn) -> int:
        h = ctypes.c_uint(0)
        fn(1, ctypes.byref(h))
        return h.value

    def _make_framebuffers(self) -> None:
        gl = self.gl
        mx = ctypes.c_int(0)
        gl.glGetIntegerv(gl.GL_MAX_SAMPLES, ctypes.byref(mx))
        samples = min(self.msaa, mx.value)
        self.samples = samples

        def fbo_with(color_samples):
            fbo = self._gen(gl.glGenFramebuffers)
            gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, fbo)
            rbs = []
            for fmt, attach in ((gl.GL_RGBA8, gl.GL_COLOR_ATTACHMENT0),
                                (gl.GL_DEPTH_COMPONENT24, gl.GL_DEPTH_ATTACHMENT)):
                rb = self._gen(gl.glGenRenderbuffers)
                gl.glBindRenderbuffer(gl.GL_RENDERBUFFER, rb)
                gl.glRenderbufferStorageMultisample(gl.GL_RENDERBUFFER, color_samples, fmt, self.w, self.h)
                gl.glFramebufferRenderbuffer(gl.GL_FRAMEBUFFER, attach, gl.GL_RENDERBUFFER, rb)
                rbs.append(rb)
            status = gl.glCheckFramebufferStatus(gl.GL_FRAMEBUFFER)
            if status != gl.GL_FRAMEBUFFER_COMPLETE:
                raise RuntimeError(f"offscreen framebuffer incomplete (status 0x{status:x})")
            return fbo
        self.fbo_draw = fbo_with(samples)
        self.fbo_read = fbo_with(0) if samples > 0 else self.fbo_draw
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)

    def _upload(self, target, buf: int, arr: np.ndarray) -> None:
        """Refresh a buffer in place; reallocate (with headroom) only when it grew."""
        gl = self.gl
        gl.glBindBuffer(target, buf)
        nbytes = arr.nbytes
        if nbytes > self.capacity.get(buf, 0):
            cap = max(nbytes + nbytes // 4, 1024)
            gl.glBufferData(target, cap, None, gl.GL_DYNAMIC_DRAW)
            self.capacity[buf] = cap
        if nbytes:
            gl.glBufferSubData(target, 0, nbytes, arr.ctypes.data)

    def _update_mesh(self, v, n, t, c) -> None:
        gl = self.gl
        gl.glBindVertexArray(self.mesh_vao)
        self._upload(gl.GL_ARRAY_BUFFER, self.vbo_pos, v)
        gl.glVertexAttribPointer(0, 3, gl.GL_FLOAT, gl.GL_FALSE, 12, 0)
        gl.glEnableVertexAttribArray(0)
        self._upload(gl.GL_ARRAY_BUFFER, self.vbo_nrm, n)
        gl.glVertexAttribPointer(1, 3, gl.GL_FLOAT, gl.GL_FALSE, 12, 0)
        gl.glEnableVertexAttribArray(1)
        if c is None:
            gl.glDisableVertexAttribArray(2)
            gl.glVertexAttrib3f(2, *rs.MESH_COLOR)
            self.col_cache = None
        else:
            if self.col_cache is None or self.col_cache.shape != c.shape or not np.array_equal(self.col_cache, c):
                c = np.ascontiguousarray(c)
                self._upload(gl.GL_ARRAY_BUFFER, self.vbo_col, c)
                self.col_cache = c.copy()
            gl.glBindBuffer(gl.GL_ARRAY_BUFFER, self.vbo_col)
            gl.glVertexAttribPointer(2, 3, gl.GL_FLOAT, gl.GL_FALSE, 12, 0)
            gl.glEnableVertexAttribArray(2)
        if self.tri_cache is None or self.tri_cache.shape != t.shape or not np.array_equal(self.tri_cache, t):
            self._upload(gl.GL_ELEMENT_ARRAY_BUFFER, self.ebo, t)
            self.tri_cache = t.copy()
            self.n_tri = len(t)
        else:
            gl.glBindBuffer(gl.GL_ELEMENT_ARRAY_BUFFER, self.ebo)

    def draw(self, v, n, t, c, camera: Camera, prims, readback: bool):
        gl = self.gl
        self.window.switch_to()
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self.fbo_draw)
        gl.glViewport(0, 0, self.w, self.h)
        gl.glDisable(gl.GL_BLEND)
        gl.glDisable(gl.GL_CULL_FACE)
        gl.glDisable(gl.GL_DEPTH_TEST)
        gl.glDepthMask(gl.GL_TRUE)
        gl.glClear(gl.GL_DEPTH_BUFFER_BIT)

        self.bg_prog.use()
        self.bg_prog["u_top"] = rs.BG_TOP
        self.bg_prog["u_bottom"] = rs.BG_BOTTOM
        gl.glBindVertexArray(self.empty_vao)
        gl.glDrawArrays(gl.GL_TRIANGLES, 0, 3)

        if len(t):
            self._update_mesh(v, n, t, c)
            gl.glEnable(gl.GL_DEPTH_TEST)
            gl.glDepthFunc(gl.GL_LESS)
            p = self.mesh_prog
            p.use()
            vp = camera.projection_matrix(self.w / self.h) @ camera.view_matrix()
            p["u_view_proj"] = tuple(vp.astype(np.float32).ravel(order="F").tolist())
            light, to_eye = rs.light_vectors(camera.view_direction, camera.up)
            p["u_light"] = tuple(light.tolist())
            p["u_to_eye"] = tuple(to_eye.tolist())
            p["u_up"] = tuple(camera.up.tolist())
            p["u_sky"] = rs.SKY
            p["u_ground"] = rs.GROUND
            p["u_strength"] = (rs.KEY_STRENGTH, rs.AMBIENT_STRENGTH, rs.SPECULAR_STRENGTH, rs.SHININESS)
            gl.glDrawElements(gl.GL_TRIANGLES, 3 * len(t), gl.GL_UNSIGNED_INT, None)
            gl.glDisable(gl.GL_DEPTH_TEST)

        ov = rs.overlay_vertices(prims)
        if len(ov):
            # The skeleton is drawn without depth test so it shows through the skin.
            gl.glBindVertexArray(self.ov_vao)
            self._upload(gl.GL_ARRAY_BUFFER, self.vbo_ov, ov)
            for loc, size, off in ((0, 2, 0), (1, 2, 8), (2, 4, 16)):
                gl.glVertexAttribPointer(loc, size, gl.GL_FLOAT, gl.GL_FALSE, 32, off)
                gl.glEnableVertexAttribArray(loc)
            self.ov_prog.use()
            self.ov_prog["u_size"] = (float(self.w), float(self.h))
            gl.glDrawArrays(gl.GL_TRIANGLES, 0, len(ov))
        gl.glBindVertexArray(0)
        gl.glUseProgram(0)

        if self.fbo_read != self.fbo_draw:
            gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, self.fbo_draw)
            gl.glBindFramebuffer(gl.GL_DRAW_FRAMEBUFFER, self.fbo_read)
            gl.glBlitFramebuffer(0, 0, self.w, self.h, 0, 0, self.w, self.h,
                                 gl.GL_COLOR_BUFFER_BIT, gl.GL_NEAREST)
        err = gl.glGetError()
        if err:
            raise RuntimeError(f"OpenGL error 0x{err:x} while drawing")
        if not readback:
            return None
        gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, self.fbo_read)
        gl.glPixelStorei(gl.GL_PACK_ALIGNMENT, 1)
        gl.glReadPixels(0, 0, self.w, self.h, gl.GL_RGB, gl.GL_UNSIGNED_BYTE, self.pixels.ctypes.data)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)
        # GL rows run bottom-up; images run top-down.
        return self.pixels[::-1].copy()

    def blit_to_window(self, window) -> None:
        gl = self.gl
        window.switch_to()
        fw, fh = window.get_framebuffer_size()
        gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, self.fbo_read)
        gl.glBindFramebuffer(gl.GL_DRAW_FRAMEBUFFER, 0)
        gl.glViewport(0, 0, fw, fh)
        gl.glClearColor(*rs.BG_BOTTOM, 1.0)
        gl.glClear(gl.GL_COLOR_BUFFER_BIT)
        # Keep the frame's aspect: letterbox into the window.
        scale = min(fw / self.w, fh / self.h)
        dw, dh = int(self.w * scale), int(self.h * scale)
        x0, y0 = (fw - dw) // 2, (fh - dh) // 2
        gl.glBlitFramebuffer(0, 0, self.w, self.h, x0, y0, x0 + dw, y0 + dh,
                             gl.GL_COLOR_BUFFER_BIT, gl.GL_LINEAR)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)
