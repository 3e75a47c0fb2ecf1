"""The OpenGL side of a Renderer: context (a pyglet window, hidden or shown, or pyglet's
headless EGL), shader programs, vertex buffers and the offscreen framebuffers.

What keeps frames cheap on software GL (Mesa's llvmpipe, where the "GPU" is the CPU):

- antialiasing by renderer (:func:`pick_antialias`): multisampling on hardware, FXAA or none
  on a software rasterizer, where 4x MSAA costs 2-3x the frame;
- triangles reordered once for vertex locality (:func:`locality_order`): llvmpipe shades the
  vertices of each batch of indices, so a mesh whose triangles jump across the vertex array is
  shaded several times over;
- the faces turned away from the camera culled when the mesh is a closed, consistently wound
  surface (:func:`closed_orientation`; otherwise both sides are drawn and lit);
- only what changed is uploaded, and a frame whose inputs are all unchanged is not drawn at all
  (the last one is kept);
- skinning on the GPU (:meth:`GLState.draw_skinned`): the skin's rest data is uploaded once,
  each frame only its joint matrices (a uniform block; a float texture beyond 256 joints).

pyglet is imported here only inside :class:`GLState`, so importing this module imports no
pyglet.
"""
from __future__ import annotations

import ctypes
import os
import sys
import time

import numpy as np

from animesh.systems.render import shaders as rs
from animesh.systems.render.camera import Camera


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
        x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    except OSError as e:
        return False, f"libX11 not loadable ({e})"
    # A busy X server (another client creating a GL context on a software rasterizer) can
    # refuse a connection for a moment: try for about a second before calling it absent.
    for attempt in range(8):
        h = x11.XOpenDisplay(None)
        if h:
            x11.XCloseDisplay(h)
            return True, ""
        time.sleep(0.02 * 2 ** min(attempt, 4))
    return False, f"cannot open X display {os.environ['DISPLAY']!r}"


class NoGL(RuntimeError):
    """A reason there is no GL context, worded for the user."""


def want_headless(headless: bool | None) -> tuple[bool, str]:
    env = os.environ.get("ANIMESH_HEADLESS", "").strip().lower()
    if headless is None and env in ("1", "true", "yes"):
        headless = True
    ok, why = display_available()
    if headless is None:
        return (not ok), why
    if not headless and not ok:
        raise NoGL(why)
    return headless, why


JOINT_BLOCK_BINDING = 1  # uniform buffer binding point of the skinning matrices
SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software rasterizer", "swiftshader", "lavapipe")
# What "auto" picks on software GL. Measured on llvmpipe (2 cores, the squid at 960x540): a
# frame costs about 22 ms of CPU without antialiasing, 36 with FXAA (the extra pass makes
# llvmpipe finish the scene before it can sample it), 53 with 4x MSAA. antialias="fxaa" asks.
SOFTWARE_ANTIALIAS = "none"
HARDWARE_MSAA = 4
ANTIALIAS_MODES = ("auto", "msaa", "fxaa", "none")


def is_software_renderer(name: str) -> bool:
    """Whether a GL_RENDERER string names a CPU rasterizer."""
    low = name.lower()
    return any(k in low for k in SOFTWARE_RENDERERS)


def pick_antialias(request: str, msaa: int | None, renderer_name: str) -> tuple[str, int]:
    """(mode, samples) for a Renderer's ``antialias`` request and explicit ``msaa`` count
    (an explicit count wins: 0 is no antialiasing). "auto": MSAA on hardware, FXAA on a
    software rasterizer."""
    if msaa is not None:
        return ("msaa", int(msaa)) if int(msaa) > 0 else ("none", 0)
    if request == "auto":
        request = SOFTWARE_ANTIALIAS if is_software_renderer(renderer_name) else "msaa"
    if request == "msaa":
        return "msaa", HARDWARE_MSAA
    return request, 0


def locality_order(triangles: np.ndarray) -> np.ndarray:
    """A drawing order of triangles (T, 3) in which consecutive triangles use nearby vertices
    (sorted by their lowest vertex index), so a rasterizer that shades the vertices of each batch
    of indices shades each vertex about once. The picture is the same (opaque, depth-tested)."""
    return np.argsort(triangles.min(axis=1), kind="stable") if len(triangles) else np.zeros(0, np.int64)


def closed_orientation(triangles: np.ndarray, vertices: np.ndarray) -> int:
    """+1 when triangles (T, 3) make a closed surface wound consistently outward (every edge
    used once in each direction, positive signed volume at ``vertices`` (V, 3)), -1 when wound
    consistently inward, 0 otherwise (open, non-manifold or mixed: draw both sides). On a closed
    surface seen from outside the faces turned away are always hidden, so culling them changes
    no pixel and halves llvmpipe's work on the mesh."""
    t = np.asarray(triangles, np.int64)
    if len(t) < 4:
        return 0
    n = int(t.max()) + 1
    a, b = t.reshape(-1), t[:, [1, 2, 0]].reshape(-1)
    fwd = np.sort(a * n + b)
    if np.any(fwd[1:] == fwd[:-1]):
        return 0
    if not np.array_equal(fwd, np.sort(b * n + a)):
        return 0
    v = np.asarray(vertices, np.float64)[t]
    volume = float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum()) / 6.0
    return 1 if volume > 0 else (-1 if volume < 0 else 0)


class _LastFrame:
    """What the last frame was drawn from: copies of its input arrays and a key of the rest, so
    the next frame uploads only the arrays that changed and is skipped when nothing did."""

    def __init__(self) -> None:
        self.key = None
        self.arrays: dict[str, np.ndarray] = {}

    def changed(self, key, arrays: dict[str, np.ndarray | None]) -> set[str]:
        """Names of ``arrays`` that differ from last time (all of them when ``key`` differs, or
        "key" alone); remembers the new values."""
        out = set()
        # By identity, element by element: a key may hold the object drawn (held here, so its
        # identity cannot be reused by another while it is the last key).
        same = (isinstance(self.key, tuple) and len(self.key) == len(key)
                and all(a is b or (isinstance(a, str) and a == b) for a, b in zip(key, self.key)))
        if not same:
            out.add("key")
            self.key = key
        for name, a in arrays.items():
            old = self.arrays.get(name)
            if a is None:
                if old is not None or name not in self.arrays:
                    out.add(name)
                self.arrays[name] = None
                continue
            if old is not None and old.shape == a.shape and old.dtype == a.dtype and np.array_equal(old, a):
                continue
            out.add(name)
            if old is not None and old.shape == a.shape and old.dtype == a.dtype:
                np.copyto(old, a)
            else:
                self.arrays[name] = np.array(a, copy=True)
        return out

    def forget(self) -> None:
        self.key = None
        self.arrays.clear()


class GLState:
    """The OpenGL objects of one Renderer: context, programs, buffers, framebuffers."""

    def __init__(self, owner) -> None:
        headless, _ = want_headless(owner._headless_request)
        if "pyglet.window" in sys.modules:
            import pyglet
            # pyglet fixes headless/windowed when pyglet.window is first imported.
            if pyglet.options["headless"] != headless:
                if not headless:
                    raise NoGL("pyglet was already imported in headless mode; cannot open a window")
                if not display_available()[0]:
                    raise NoGL("pyglet was already imported for a display, and there is none")
                headless = False
        else:
            import pyglet
            pyglet.options["headless"] = headless
            pyglet.options["shadow_window"] = False
        import pyglet.window
        from pyglet import gl
        self.gl = gl
        self.w, self.h = owner.width, owner.height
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
        self._program = program
        self.antialias, self.samples = pick_antialias(owner._antialias, owner.msaa, self.info["renderer"])
        self.mesh_prog = program(rs.MESH_VS, rs.MESH_FS)
        self.bg_prog = program(rs.BG_VS, rs.BG_FS)
        self.ov_prog = program(rs.OVERLAY_VS, rs.OVERLAY_FS)
        self.skin_progs: dict[bool, object] = {}  # uniform block or not → program, made when first used
        self.skin_prog = None
        self.fxaa_prog = program(rs.FXAA_VS, rs.FXAA_FS) if self.antialias == "fxaa" else None
        self.mesh_vao, self.empty_vao, self.ov_vao, self.skin_vao = (self._gen(gl.glGenVertexArrays) for _ in range(4))
        self.vbo_pos, self.vbo_nrm, self.vbo_col, self.ebo, self.vbo_ov = (
            self._gen(gl.glGenBuffers) for _ in range(5))
        self.vbo_spos = self.vbo_snrm = self.vbo_sjoint = self.vbo_sweight = self.vbo_scol = None
        self.joint_tex = self.joint_ubo = None
        self.joint_rows = 0  # rows (joints) the joint texture has room for
        self.capacity: dict[int, int] = {}
        self.n_tri = 0
        self.cull = 0  # closed_orientation of the triangles uploaded
        self.tri_order: np.ndarray | None = None
        self.last = _LastFrame()
        self.skin_ref: tuple = ()
        self.skipped = 0  # frames not drawn because nothing changed
        self._make_framebuffers()
        self.pixels = np.empty((self.h, self.w, 3), np.uint8)
        self.fbo_text = self.tex_text = None
        self.fbo_bg = None  # the background, drawn once (single-sampled targets only)
        self.drawn = False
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
        """fbo_draw is drawn into; fbo_read holds the finished frame (read back, blitted to the
        window). MSAA: a multisampled fbo_draw resolved into fbo_read. FXAA: fbo_draw's colour
        is a texture the FXAA pass reads into fbo_read. None: one single-sampled framebuffer."""
        gl = self.gl
        mx = ctypes.c_int(0)
        gl.glGetIntegerv(gl.GL_MAX_SAMPLES, ctypes.byref(mx))
        if self.antialias == "msaa":
            self.samples = min(self.samples, mx.value)
            if self.samples <= 0:
                self.antialias = "none"
        self.fbo_tex = None

        self._fb_objects: list[tuple[str, int]] = []  # what resize deletes

        def fbo_with(color_samples, color_texture=False):
            fbo = self._gen(gl.glGenFramebuffers)
            self._fb_objects.append(("fbo", fbo))
            gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, fbo)
            if color_texture:
                self.fbo_tex = self._gen(gl.glGenTextures)
                self._fb_objects.append(("tex", self.fbo_tex))
                gl.glBindTexture(gl.GL_TEXTURE_2D, self.fbo_tex)
                gl.glTexImage2D(gl.GL_TEXTURE_2D, 0, gl.GL_RGBA8, self.w, self.h, 0, gl.GL_RGBA,
                                gl.GL_UNSIGNED_BYTE, None)
                for k in (gl.GL_TEXTURE_MIN_FILTER, gl.GL_TEXTURE_MAG_FILTER):
                    gl.glTexParameteri(gl.GL_TEXTURE_2D, k, gl.GL_LINEAR)
                for k in (gl.GL_TEXTURE_WRAP_S, gl.GL_TEXTURE_WRAP_T):
                    gl.glTexParameteri(gl.GL_TEXTURE_2D, k, gl.GL_CLAMP_TO_EDGE)
                gl.glBindTexture(gl.GL_TEXTURE_2D, 0)
                gl.glFramebufferTexture2D(gl.GL_FRAMEBUFFER, gl.GL_COLOR_ATTACHMENT0, gl.GL_TEXTURE_2D, self.fbo_tex, 0)
            attachments = (((gl.GL_DEPTH_COMPONENT24, gl.GL_DEPTH_ATTACHMENT),) if color_texture else
                           ((gl.GL_RGBA8, gl.GL_COLOR_ATTACHMENT0), (gl.GL_DEPTH_COMPONENT24, gl.GL_DEPTH_ATTACHMENT)))
            for fmt, attach in attachments:
                rb = self._gen(gl.glGenRenderbuffers)
                gl.glBindRenderbuffer(gl.GL_RENDERBUFFER, rb)
                gl.glRenderbufferStorageMultisample(gl.GL_RENDERBUFFER, color_samples, fmt, self.w, self.h)
                gl.glFramebufferRenderbuffer(gl.GL_FRAMEBUFFER, attach, gl.GL_RENDERBUFFER, rb)
                self._fb_objects.append(("rb", rb))
            status = gl.glCheckFramebufferStatus(gl.GL_FRAMEBUFFER)
            if status != gl.GL_FRAMEBUFFER_COMPLETE:
                raise RuntimeError(f"offscreen framebuffer incomplete (status 0x{status:x})")
            return fbo
        if self.antialias == "msaa":
            self.fbo_draw = fbo_with(self.samples)
            self.fbo_read = fbo_with(0)
        elif self.antialias == "fxaa":
            self.fbo_draw = fbo_with(0, color_texture=True)
            self.fbo_read = fbo_with(0)
        else:
            self.fbo_draw = self.fbo_read = fbo_with(0)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)

    def resize(self, width: int, height: int, msaa: int | None, antialias: str) -> None:
        """New offscreen framebuffers (and text and background targets) of ``width`` x
        ``height``, antialiased as ``antialias`` and ``msaa`` ask (see :func:`pick_antialias`);
        the old ones are deleted. The buffers of the mesh are kept; the next frame is drawn."""
        gl = self.gl
        self.window.switch_to()
        delete = {"fbo": gl.glDeleteFramebuffers, "rb": gl.glDeleteRenderbuffers, "tex": gl.glDeleteTextures}
        for kind, h in self._fb_objects:
            delete[kind](1, ctypes.byref(ctypes.c_uint(h)))
        if self.fbo_text is not None:
            gl.glDeleteFramebuffers(1, ctypes.byref(ctypes.c_uint(self.fbo_text)))
            gl.glDeleteTextures(1, ctypes.byref(ctypes.c_uint(self.tex_text)))
            self.fbo_text = self.tex_text = None
        self.fbo_bg = None  # made again, at the new size, by the next frame
        self.w, self.h = int(width), int(height)
        self.antialias, self.samples = pick_antialias(antialias, msaa, self.info["renderer"])
        if self.antialias == "fxaa" and self.fxaa_prog is None:
            self.fxaa_prog = self._program(rs.FXAA_VS, rs.FXAA_FS)
        self._make_framebuffers()
        self.pixels = np.empty((self.h, self.w, 3), np.uint8)
        self.last.forget()
        self.drawn = False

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

    def _set_triangles(self, t: np.ndarray, vertices: np.ndarray) -> None:
        """Upload triangles (T, 3) int32 in locality order into the element buffer, and decide
        whether faces turned away can be culled (a closed, consistently wound surface)."""
        gl = self.gl
        self.tri_order = locality_order(t)
        self._upload(gl.GL_ELEMENT_ARRAY_BUFFER, self.ebo, np.ascontiguousarray(t[self.tri_order]))
        self.n_tri = len(t)
        self.cull = closed_orientation(t, vertices)

    def _attribute(self, loc: int, buf: int, size: int, gl_type, integer: bool = False, normalized: bool = False):
        gl = self.gl
        gl.glBindBuffer(gl.GL_ARRAY_BUFFER, buf)
        if integer:
            gl.glVertexAttribIPointer(loc, size, gl_type, 0, 0)
        else:
            gl.glVertexAttribPointer(loc, size, gl_type, gl.GL_TRUE if normalized else gl.GL_FALSE, 0, 0)
        gl.glEnableVertexAttribArray(loc)

    def _colors(self, vao_buf: int, c, changed: bool) -> None:
        """Attribute 2 of the bound VAO: per-vertex colours (uploaded when changed) or the
        default mesh colour."""
        gl = self.gl
        if c is None:
            gl.glDisableVertexAttribArray(2)
            gl.glVertexAttrib3f(2, *rs.MESH_COLOR)
        else:
            if changed:
                self._upload(gl.GL_ARRAY_BUFFER, vao_buf, np.ascontiguousarray(c))
            self._attribute(2, vao_buf, 3, gl.GL_FLOAT)

    def _update_mesh(self, v, n, t, c, changed: set[str]) -> None:
        gl = self.gl
        gl.glBindVertexArray(self.mesh_vao)
        if "v" in changed:
            self._upload(gl.GL_ARRAY_BUFFER, self.vbo_pos, v)
        self._attribute(0, self.vbo_pos, 3, gl.GL_FLOAT)
        if "n" in changed:
            self._upload(gl.GL_ARRAY_BUFFER, self.vbo_nrm, n)
        self._attribute(1, self.vbo_nrm, 3, gl.GL_FLOAT)
        self._colors(self.vbo_col, c, "c" in changed)
        if "t" in changed or "mode" in changed:
            self._set_triangles(t, v)
        else:
            gl.glBindBuffer(gl.GL_ELEMENT_ARRAY_BUFFER, self.ebo)

    def _update_skin(self, skin, mats, c, changed: set[str]) -> None:
        """The skinned VAO: the skin's rest data when it is another skin than last time, the
        joint matrices (J, 3, 4) float32 every frame they change."""
        gl = self.gl
        if self.vbo_spos is None:
            self.vbo_spos, self.vbo_snrm, self.vbo_sjoint, self.vbo_sweight, self.vbo_scol, self.joint_ubo = (
                self._gen(gl.glGenBuffers) for _ in range(6))
            self.joint_tex = self._gen(gl.glGenTextures)
        block = len(mats) <= rs.MAX_UBO_JOINTS
        if block not in self.skin_progs:
            prog = self._program(rs.skin_vertex_shader(block), rs.MESH_FS)
            if block:
                gl.glUniformBlockBinding(prog.id, gl.glGetUniformBlockIndex(prog.id, b"Joints"), JOINT_BLOCK_BINDING)
            self.skin_progs[block] = prog
        if self.skin_prog is not self.skin_progs[block]:
            changed.add("mats")
        self.skin_prog = self.skin_progs[block]
        gl.glBindVertexArray(self.skin_vao)
        ref = (skin, skin.rest_vertices, skin.rest_normals, skin.joints, skin.weights)
        fresh = len(self.skin_ref) != len(ref) or any(a is not b for a, b in zip(self.skin_ref, ref))
        if fresh:
            self._upload(gl.GL_ARRAY_BUFFER, self.vbo_spos, np.ascontiguousarray(skin.rest_vertices, np.float32))
            self._upload(gl.GL_ARRAY_BUFFER, self.vbo_snrm, np.ascontiguousarray(skin.rest_normals, np.float32))
            self._upload(gl.GL_ARRAY_BUFFER, self.vbo_sjoint, np.ascontiguousarray(skin.joints, np.uint16))
            self._upload(gl.GL_ARRAY_BUFFER, self.vbo_sweight, np.ascontiguousarray(skin.weights, np.float32))
            self.skin_ref = ref
        self._attribute(0, self.vbo_spos, 3, gl.GL_FLOAT)
        self._attribute(1, self.vbo_snrm, 3, gl.GL_FLOAT)
        self._attribute(3, self.vbo_sjoint, 4, gl.GL_UNSIGNED_SHORT, integer=True)
        self._attribute(4, self.vbo_sweight, 4, gl.GL_FLOAT)
        self._colors(self.vbo_scol, c, "c" in changed or fresh)
        if "t" in changed or "mode" in changed or fresh:
            self._set_triangles(np.ascontiguousarray(skin.triangles, np.int32), skin.rest_vertices)
        else:
            gl.glBindBuffer(gl.GL_ELEMENT_ARRAY_BUFFER, self.ebo)
        if block:
            if "mats" in changed or fresh:
                self._upload(gl.GL_UNIFORM_BUFFER, self.joint_ubo, mats)
            gl.glBindBufferBase(gl.GL_UNIFORM_BUFFER, JOINT_BLOCK_BINDING, self.joint_ubo)
            return
        gl.glActiveTexture(gl.GL_TEXTURE0)
        gl.glBindTexture(gl.GL_TEXTURE_2D, self.joint_tex)
        j = len(mats)
        if j > self.joint_rows:
            limit = ctypes.c_int(0)
            gl.glGetIntegerv(gl.GL_MAX_TEXTURE_SIZE, ctypes.byref(limit))
            if j > limit.value:
                raise RuntimeError(f"{j} joints do not fit a {limit.value}-texel texture")
            rows = min(max(j, 2 * self.joint_rows, 64), limit.value)
            gl.glTexImage2D(gl.GL_TEXTURE_2D, 0, gl.GL_RGBA32F, 3, rows, 0, gl.GL_RGBA, gl.GL_FLOAT, None)
            for k in (gl.GL_TEXTURE_MIN_FILTER, gl.GL_TEXTURE_MAG_FILTER):
                gl.glTexParameteri(gl.GL_TEXTURE_2D, k, gl.GL_NEAREST)
            self.joint_rows = rows
            changed.add("mats")
        if "mats" in changed or fresh:
            gl.glPixelStorei(gl.GL_UNPACK_ALIGNMENT, 4)
            gl.glTexSubImage2D(gl.GL_TEXTURE_2D, 0, 0, 0, 3, j, gl.GL_RGBA, gl.GL_FLOAT, mats.ctypes.data)

    def draw(self, v, n, t, c, camera: Camera, prims, readback: bool, text_patch=None):
        """One frame of a posed mesh (vertices, normals (V, 3) float32, triangles (T, 3) int32,
        colours (V, 3) or None) into the offscreen framebuffer; returns it as (H, W, 3) uint8
        when ``readback``, else None. text_patch : (h, w, 3) uint8 pasted at the bottom left."""
        ov = rs.overlay_vertices(prims)
        changed = self._changed(("cpu",), {"view": self._view(camera), "v": v, "n": n, "t": t, "c": c, "ov": ov,
                                           "text": text_patch})
        if changed is None:
            return self.read_frame() if readback else None
        return self._frame(lambda: self._update_mesh(v, n, t, c, changed), self.mesh_prog, len(t), camera, ov,
                           readback, text_patch)

    def draw_skinned(self, skin, mats, c, camera: Camera, prims, readback: bool, text_patch=None):
        """One frame of ``skin`` (a components.skin.Skin: rest data uploaded when another skin is
        given) posed on the GPU by ``mats`` (J, 3, 4) float32, as :meth:`draw`."""
        ov = rs.overlay_vertices(prims)
        changed = self._changed(("gpu", skin), {"view": self._view(camera), "mats": mats, "c": c, "ov": ov,
                                                    "text": text_patch})
        if changed is None:
            return self.read_frame() if readback else None
        return self._frame(lambda: self._update_skin(skin, mats, c, changed), self.skin_prog, len(skin.triangles),
                           camera, ov, readback, text_patch, skinned=True)

    def _changed(self, key: tuple, inputs: dict) -> set | None:
        """The names of ``inputs`` that differ from the last frame's (with "mode" when the kind
        of frame ``key`` changed), or None when nothing did and that frame can be shown again."""
        changed = self.last.changed(key, inputs)
        if not changed and self.drawn:
            self.skipped += 1
            return None
        if "key" in changed:
            changed.add("mode")
        return changed

    def _view(self, camera: Camera) -> np.ndarray:
        """What of the camera a frame depends on: view-projection (4, 4) and up, as one array."""
        vp = camera.projection_matrix(self.w / self.h) @ camera.view_matrix()
        return np.concatenate([vp.ravel(), camera.up])

    def _frame(self, bind_mesh, prog, n_tri, camera, ov, readback, text_patch, skinned=False):
        gl = self.gl
        self.window.switch_to()
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self.fbo_draw)
        gl.glViewport(0, 0, self.w, self.h)
        gl.glDisable(gl.GL_BLEND)
        gl.glDisable(gl.GL_CULL_FACE)
        gl.glDisable(gl.GL_DEPTH_TEST)
        gl.glDepthMask(gl.GL_TRUE)
        gl.glClear(gl.GL_DEPTH_BUFFER_BIT)

        if self.antialias == "msaa":  # GL 3.3 cannot blit into a multisampled framebuffer
            self._draw_background()
        else:
            # The gradient is drawn once and copied after: a copy costs a tenth of shading
            # every pixel again on llvmpipe.
            if self.fbo_bg is None:
                self.fbo_bg = self._single_fbo()
                self._draw_background()
            self._blit(self.fbo_bg, self.fbo_draw)
            gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self.fbo_draw)

        if n_tri:
            bind_mesh()
            prog = self.skin_prog if skinned else prog
            gl.glEnable(gl.GL_DEPTH_TEST)
            gl.glDepthFunc(gl.GL_LESS)
            if self.cull:
                gl.glEnable(gl.GL_CULL_FACE)
                gl.glFrontFace(gl.GL_CCW)
                gl.glCullFace(gl.GL_BACK if self.cull > 0 else gl.GL_FRONT)
            p = prog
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
            if skinned and self.skin_prog is not self.skin_progs.get(True):
                p["u_joint_rows"] = 0
            gl.glDrawElements(gl.GL_TRIANGLES, 3 * n_tri, gl.GL_UNSIGNED_INT, None)
            gl.glDisable(gl.GL_DEPTH_TEST)
            gl.glDisable(gl.GL_CULL_FACE)
            if skinned:
                gl.glBindTexture(gl.GL_TEXTURE_2D, 0)

        if self.antialias == "fxaa":
            # Before the overlay: its flat discs and bars stay crisp, only the shaded mesh's
            # edges are smoothed.
            self._fxaa()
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

        if self.antialias == "msaa":
            gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, self.fbo_draw)
            gl.glBindFramebuffer(gl.GL_DRAW_FRAMEBUFFER, self.fbo_read)
            gl.glBlitFramebuffer(0, 0, self.w, self.h, 0, 0, self.w, self.h,
                                 gl.GL_COLOR_BUFFER_BIT, gl.GL_NEAREST)
        if text_patch is not None:
            self._paste_text(text_patch)
        self.drawn = True
        err = gl.glGetError()
        if err:
            self.last.forget()
            raise RuntimeError(f"OpenGL error 0x{err:x} while drawing")
        return self.read_frame() if readback else None

    def _draw_background(self) -> None:
        """The vertical gradient into the bound framebuffer (one triangle over the viewport)."""
        gl = self.gl
        self.bg_prog.use()
        self.bg_prog["u_top"] = rs.BG_TOP
        self.bg_prog["u_bottom"] = rs.BG_BOTTOM
        gl.glBindVertexArray(self.empty_vao)
        gl.glDrawArrays(gl.GL_TRIANGLES, 0, 3)

    def _single_fbo(self) -> int:
        """A framebuffer with one single-sampled RGBA8 colour renderbuffer of the frame's size."""
        gl = self.gl
        fbo = self._gen(gl.glGenFramebuffers)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, fbo)
        rb = self._gen(gl.glGenRenderbuffers)
        self._fb_objects += [("fbo", fbo), ("rb", rb)]
        gl.glBindRenderbuffer(gl.GL_RENDERBUFFER, rb)
        gl.glRenderbufferStorage(gl.GL_RENDERBUFFER, gl.GL_RGBA8, self.w, self.h)
        gl.glFramebufferRenderbuffer(gl.GL_FRAMEBUFFER, gl.GL_COLOR_ATTACHMENT0, gl.GL_RENDERBUFFER, rb)
        status = gl.glCheckFramebufferStatus(gl.GL_FRAMEBUFFER)
        if status != gl.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError(f"background framebuffer incomplete (status 0x{status:x})")
        return fbo

    def _blit(self, src: int, dst: int) -> None:
        gl = self.gl
        gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, src)
        gl.glBindFramebuffer(gl.GL_DRAW_FRAMEBUFFER, dst)
        gl.glBlitFramebuffer(0, 0, self.w, self.h, 0, 0, self.w, self.h, gl.GL_COLOR_BUFFER_BIT, gl.GL_NEAREST)

    def _fxaa(self) -> None:
        """The FXAA pass: fbo_draw's colour texture → fbo_read, which later drawing goes to."""
        gl = self.gl
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self.fbo_read)
        self.fxaa_prog.use()
        self.fxaa_prog["u_frame"] = 0
        self.fxaa_prog["u_texel"] = (1.0 / self.w, 1.0 / self.h)
        gl.glActiveTexture(gl.GL_TEXTURE0)
        gl.glBindTexture(gl.GL_TEXTURE_2D, self.fbo_tex)
        gl.glBindVertexArray(self.empty_vao)
        gl.glDrawArrays(gl.GL_TRIANGLES, 0, 3)
        gl.glBindTexture(gl.GL_TEXTURE_2D, 0)

    def read_frame(self) -> np.ndarray:
        """The last drawn frame (resolved, text included) as (H, W, 3) uint8, row 0 at the top."""
        gl = self.gl
        self.window.switch_to()
        gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, self.fbo_read)
        gl.glPixelStorei(gl.GL_PACK_ALIGNMENT, 1)
        gl.glReadPixels(0, 0, self.w, self.h, gl.GL_RGB, gl.GL_UNSIGNED_BYTE, self.pixels.ctypes.data)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)
        # GL rows run bottom-up; images run top-down.
        return self.pixels[::-1].copy()

    def _paste_text(self, patch: np.ndarray) -> None:
        """Blit the text patch into the resolved framebuffer: a texture upload and a
        framebuffer blit, no shader, so it behaves the same on llvmpipe, EGL and GLX.
        It goes into the single-sampled target because GL 3.3 cannot blit into a
        multisampled one."""
        gl = self.gl
        if self.fbo_text is None:
            self.tex_text = self._gen(gl.glGenTextures)
            gl.glBindTexture(gl.GL_TEXTURE_2D, self.tex_text)
            gl.glTexImage2D(gl.GL_TEXTURE_2D, 0, gl.GL_RGB8, self.w, self.h, 0, gl.GL_RGB,
                            gl.GL_UNSIGNED_BYTE, None)
            for k in (gl.GL_TEXTURE_MIN_FILTER, gl.GL_TEXTURE_MAG_FILTER):
                gl.glTexParameteri(gl.GL_TEXTURE_2D, k, gl.GL_NEAREST)
            self.fbo_text = self._gen(gl.glGenFramebuffers)
            gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self.fbo_text)
            gl.glFramebufferTexture2D(gl.GL_FRAMEBUFFER, gl.GL_COLOR_ATTACHMENT0, gl.GL_TEXTURE_2D,
                                      self.tex_text, 0)
            status = gl.glCheckFramebufferStatus(gl.GL_FRAMEBUFFER)
            if status != gl.GL_FRAMEBUFFER_COMPLETE:
                raise RuntimeError(f"text framebuffer incomplete (status 0x{status:x})")
        ph, pw = patch.shape[:2]
        up = np.ascontiguousarray(patch[::-1], dtype=np.uint8)
        gl.glBindTexture(gl.GL_TEXTURE_2D, self.tex_text)
        gl.glPixelStorei(gl.GL_UNPACK_ALIGNMENT, 1)
        gl.glTexSubImage2D(gl.GL_TEXTURE_2D, 0, 0, 0, pw, ph, gl.GL_RGB, gl.GL_UNSIGNED_BYTE, up.ctypes.data)
        gl.glBindTexture(gl.GL_TEXTURE_2D, 0)
        x0, y0 = rs.text_origin(patch, self.h)
        gy0 = self.h - y0 - ph
        gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, self.fbo_text)
        gl.glBindFramebuffer(gl.GL_DRAW_FRAMEBUFFER, self.fbo_read)
        gl.glBlitFramebuffer(0, 0, pw, ph, x0, gy0, x0 + pw, gy0 + ph, gl.GL_COLOR_BUFFER_BIT, gl.GL_NEAREST)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)

    def blit_to_window(self, window, rect=None) -> None:
        """The last frame into the window's back buffer: letterboxed over the whole window
        (cleared first), or, with ``rect`` = (x, y, w, h) in framebuffer pixels from the top
        left, scaled into that rectangle only."""
        gl = self.gl
        window.switch_to()
        fw, fh = window.get_framebuffer_size()
        gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, self.fbo_read)
        gl.glBindFramebuffer(gl.GL_DRAW_FRAMEBUFFER, 0)
        if rect is not None:
            x, y, w, h = (int(v) for v in rect)
            gl.glBlitFramebuffer(0, 0, self.w, self.h, x, fh - y - h, x + w, fh - y,
                                 gl.GL_COLOR_BUFFER_BIT, gl.GL_NEAREST if (w, h) == (self.w, self.h) else gl.GL_LINEAR)
            gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)
            return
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

    def read_window(self, window) -> np.ndarray:
        """What the window shows, as (fh, fw, 3) uint8 at its framebuffer size, row 0 at the top.

        The front buffer of an X window is not reliably readable (pixel ownership, compositors),
        so the last frame is blitted to the back buffer again, exactly as :meth:`blit_to_window`
        does before a flip, and that is read; the next present overwrites it."""
        gl = self.gl
        self.blit_to_window(window)
        fw, fh = window.get_framebuffer_size()
        out = np.empty((fh, fw, 3), np.uint8)
        gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, 0)
        gl.glReadBuffer(gl.GL_BACK)
        gl.glPixelStorei(gl.GL_PACK_ALIGNMENT, 1)
        gl.glReadPixels(0, 0, fw, fh, gl.GL_RGB, gl.GL_UNSIGNED_BYTE, out.ctypes.data)
        err = gl.glGetError()
        if err:
            raise RuntimeError(f"OpenGL error 0x{err:x} while reading the window")
        return out[::-1].copy()
