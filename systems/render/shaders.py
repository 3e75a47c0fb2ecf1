"""What a frame looks like, written twice: GLSL for the OpenGL path and numpy for the software
fallback, so the two backends agree (same lighting, colours, skeleton overlay).

Lighting is done in world space with lights tied to the camera: a key light from the camera's
side (a little above and to the left), a sky/ground hemisphere ambient and a Blinn highlight.
Meshes are lit two-sided because scene and file meshes do not all wind consistently.

Screen coordinates everywhere are pixels, x to the right, y down, pixel (i, j) centred at
(i + 0.5, j + 0.5): image row j is screen y.
"""
from __future__ import annotations

import functools

import numpy as np

# Colours, float RGB in [0, 1].
MESH_COLOR = (0.93, 0.50, 0.42)
BG_TOP = (0.23, 0.27, 0.34)
BG_BOTTOM = (0.07, 0.08, 0.11)
BONE_COLOR = (1.00, 0.84, 0.18)
JOINT_COLOR = (0.96, 0.96, 1.00)
HIGHLIGHT_COLOR = (0.15, 0.90, 1.00)
OUTLINE_COLOR = (0.05, 0.05, 0.07)
TEXT_COLOR = (230, 230, 210)  # uint8: the text box is pasted, not lit
TEXT_BOX_COLOR = (12, 14, 20)
SKY = (0.55, 0.60, 0.70)
GROUND = (0.22, 0.18, 0.17)

# Overlay sizes in pixels.
BONE_HALF_WIDTH = 1.6
JOINT_RADIUS = 3.5
HIGHLIGHT_RADIUS = 5.5
OUTLINE = 1.4
TEXT_MARGIN = 4  # text box distance from the frame's left and bottom edges
TEXT_PAD = 3

# Key light in camera coordinates (right, up, towards the camera).
KEY_LIGHT_CAMERA = np.array([-0.35, 0.45, 1.0]) / np.linalg.norm([-0.35, 0.45, 1.0])
KEY_STRENGTH, AMBIENT_STRENGTH, SPECULAR_STRENGTH, SHININESS = 0.80, 0.42, 0.22, 40.0

MESH_VS = """#version 330 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_color;
uniform mat4 u_view_proj;
out vec3 v_normal;
out vec3 v_color;
void main() {
    v_normal = a_normal;
    v_color = a_color;
    gl_Position = u_view_proj * vec4(a_position, 1.0);
}
"""

# The same mesh skinned on the GPU (linear blend, four influences, as systems.kernels.skinning):
# each joint's (3, 4) skinning matrix is three vec4 rows, uploaded once per frame into a uniform
# block (up to MAX_UBO_JOINTS joints: the 16 KiB every GL 3.3 guarantees; llvmpipe reads it much
# faster than a texture) or, for larger skeletons, a float texture of three RGBA32F texels per
# joint. Normals are blended by the same matrices and normalised per fragment.
MAX_UBO_JOINTS = 256

_SKIN_VS = """#version 330 core
#ifdef JOINT_UBO
layout(std140) uniform Joints { vec4 u_rows[3 * MAX_UBO_JOINTS]; };
#define ROW(j, k) u_rows[3 * (j) + (k)]
#else
uniform sampler2D u_joint_rows;  // (3, J) texels
#define ROW(j, k) texelFetch(u_joint_rows, ivec2(k, j), 0)
#endif
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_color;
layout(location = 3) in uvec4 a_joints;
layout(location = 4) in vec4 a_weights;
uniform mat4 u_view_proj;
out vec3 v_normal;
out vec3 v_color;
void main() {
    vec4 r0 = vec4(0.0), r1 = vec4(0.0), r2 = vec4(0.0);
    for (int k = 0; k < 4; ++k) {
        int j = int(a_joints[k]);
        float w = a_weights[k];
        r0 += w * ROW(j, 0);
        r1 += w * ROW(j, 1);
        r2 += w * ROW(j, 2);
    }
    vec4 p = vec4(a_position, 1.0);
    v_normal = vec3(dot(r0.xyz, a_normal), dot(r1.xyz, a_normal), dot(r2.xyz, a_normal));
    v_color = a_color;
    gl_Position = u_view_proj * vec4(dot(r0, p), dot(r1, p), dot(r2, p), 1.0);
}
"""


def skin_vertex_shader(uniform_block: bool) -> str:
    """The skinning vertex shader reading joint rows from the uniform block or the texture."""
    head, rest = _SKIN_VS.split("\n", 1)
    defines = f"#define MAX_UBO_JOINTS {MAX_UBO_JOINTS}\n" + ("#define JOINT_UBO\n" if uniform_block else "")
    return head + "\n" + defines + rest


MESH_FS = """#version 330 core
in vec3 v_normal;
in vec3 v_color;
uniform vec3 u_light;     // unit, world, towards the light
uniform vec3 u_to_eye;    // unit, world, towards the camera (directional approximation)
uniform vec3 u_up;        // unit, world, camera up for the hemisphere ambient
uniform vec3 u_sky;
uniform vec3 u_ground;
uniform vec4 u_strength;  // key, ambient, specular, shininess
out vec4 frag;
void main() {
    vec3 n = normalize(v_normal);
    if (dot(n, u_to_eye) < 0.0) n = -n;
    float diffuse = max(dot(n, u_light), 0.0);
    vec3 h = normalize(u_light + u_to_eye);
    float spec = pow(max(dot(n, h), 0.0), u_strength.w);
    vec3 ambient = mix(u_ground, u_sky, 0.5 + 0.5 * dot(n, u_up));
    vec3 c = v_color * (u_strength.x * diffuse + u_strength.y * ambient) + u_strength.z * spec;
    frag = vec4(clamp(c, 0.0, 1.0), 1.0);
}
"""

BG_VS = """#version 330 core
out float v_t;
void main() {
    // One triangle covering the viewport, no vertex buffer needed.
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    v_t = p.y;
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
"""

BG_FS = """#version 330 core
in float v_t;
uniform vec3 u_top;
uniform vec3 u_bottom;
out vec4 frag;
void main() { frag = vec4(mix(u_bottom, u_top, clamp(v_t, 0.0, 1.0)), 1.0); }
"""

# Fast approximate antialiasing as one full-screen pass over the resolved frame, for software
# GL where multisampling costs a multiple of the frame: where the local luma contrast is high
# the pixel is blended along the edge (perpendicular to the luma gradient), with the longer
# blend kept only while it stays inside the neighbourhood's luma range.
FXAA_VS = BG_VS.replace("out float v_t;", "out vec2 v_uv;").replace("v_t = p.y;", "v_uv = p;")

FXAA_FS = """#version 330 core
in vec2 v_uv;
uniform sampler2D u_frame;
uniform vec2 u_texel;        // 1 / size
out vec4 frag;
float luma(vec3 c) { return dot(c, vec3(0.299, 0.587, 0.114)); }
void main() {
    vec3 m = texture(u_frame, v_uv).rgb;
    float lm = luma(m);
    float lnw = luma(texture(u_frame, v_uv + vec2(-1.0, 1.0) * u_texel).rgb);
    float lne = luma(texture(u_frame, v_uv + vec2(1.0, 1.0) * u_texel).rgb);
    float lsw = luma(texture(u_frame, v_uv + vec2(-1.0, -1.0) * u_texel).rgb);
    float lse = luma(texture(u_frame, v_uv + vec2(1.0, -1.0) * u_texel).rgb);
    float lo = min(lm, min(min(lnw, lne), min(lsw, lse)));
    float hi = max(lm, max(max(lnw, lne), max(lsw, lse)));
    if (hi - lo < max(0.0312, hi * 0.125)) { frag = vec4(m, 1.0); return; }
    vec2 dir = vec2(-((lnw + lne) - (lsw + lse)), (lnw + lsw) - (lne + lse));
    float reduce = max((lnw + lne + lsw + lse) * 0.03125, 1.0 / 128.0);
    dir = clamp(dir / (min(abs(dir.x), abs(dir.y)) + reduce), vec2(-8.0), vec2(8.0)) * u_texel;
    vec3 a = 0.5 * (texture(u_frame, v_uv - dir / 6.0).rgb + texture(u_frame, v_uv + dir / 6.0).rgb);
    vec3 b = 0.5 * a + 0.25 * (texture(u_frame, v_uv - dir * 0.5).rgb + texture(u_frame, v_uv + dir * 0.5).rgb);
    float lb = luma(b);
    frag = vec4((lb < lo || lb > hi) ? a : b, 1.0);
}
"""

OVERLAY_VS = """#version 330 core
layout(location = 0) in vec2 a_pixel;
layout(location = 1) in vec2 a_local;
layout(location = 2) in vec4 a_color;
uniform vec2 u_size;
out vec2 v_local;
out vec4 v_color;
void main() {
    v_local = a_local;
    v_color = a_color;
    gl_Position = vec4(a_pixel.x / u_size.x * 2.0 - 1.0, 1.0 - a_pixel.y / u_size.y * 2.0, 0.0, 1.0);
}
"""

OVERLAY_FS = """#version 330 core
in vec2 v_local;
in vec4 v_color;
out vec4 frag;
void main() {
    // Discs carry a local coordinate in [-1, 1]^2; bone quads carry (0, 0).
    if (dot(v_local, v_local) > 1.0) discard;
    frag = v_color;
}
"""


def light_vectors(view_dir: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-space unit vectors (light (3,), to_eye (3,)) for a camera looking along
    ``view_dir`` with orthonormal ``up``."""
    fwd = np.asarray(view_dir, float)
    up = np.asarray(up, float)
    right = np.cross(fwd, up)
    k = KEY_LIGHT_CAMERA
    light = k[0] * right + k[1] * up - k[2] * fwd
    return light / np.linalg.norm(light), -fwd


def shade(normals: np.ndarray, base: np.ndarray, view_dir, up) -> np.ndarray:
    """The fragment shader's formula in numpy: normals (N, 3), base colours (N, 3) or (3,)
    -> (N, 3) float32 in [0, 1]."""
    n = np.asarray(normals, np.float32)
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    light, to_eye = light_vectors(view_dir, up)
    light, to_eye, upv = (np.asarray(a, np.float32) for a in (light, to_eye, up))
    n = np.where((n @ to_eye)[:, None] < 0.0, -n, n)
    diffuse = np.maximum(n @ light, 0.0)[:, None]
    h = light + to_eye
    h /= np.linalg.norm(h)
    spec = (np.maximum(n @ h, 0.0) ** np.float32(SHININESS))[:, None]
    t = (0.5 + 0.5 * (n @ upv))[:, None]
    ambient = np.asarray(GROUND, np.float32) * (1 - t) + np.asarray(SKY, np.float32) * t
    c = np.asarray(base, np.float32) * (KEY_STRENGTH * diffuse + AMBIENT_STRENGTH * ambient) \
        + SPECULAR_STRENGTH * spec
    return np.clip(c, 0.0, 1.0).astype(np.float32)


def background(width: int, height: int) -> np.ndarray:
    """The vertical gradient as (H, W, 3) float32, the way the GL path draws it."""
    t = 1.0 - (np.arange(height, dtype=np.float32) + 0.5) / height
    col = np.asarray(BG_BOTTOM, np.float32) * (1 - t[:, None]) + np.asarray(BG_TOP, np.float32) * t[:, None]
    return np.broadcast_to(col[:, None, :], (height, width, 3)).copy()


def overlay_primitives(screen: np.ndarray, visible: np.ndarray, parents: np.ndarray,
                       highlight=None, scale: float = 1.0) -> list[tuple]:
    """The skeleton overlay as 2-D primitives in drawing order.

    screen : (J, 2) pixel positions; visible : (J,) bool (in front of the camera);
    parents : (J,) int, -1 for roots; highlight : iterable of joint indices or None;
    scale : multiplies bone widths and joint radii (thin skeletons over thin limbs).
    Returns a list of ``(kind, a (2,), b (2,), size, rgb)``: kind "bar" is a flat-ended bar of
    half-width ``size`` from a to b, kind "disc" a disc of radius ``size`` centred on a.
    Dark outlines come first so the fills sit on top of every outline; the highlighted bones and
    joints are filled last, so a candidate stays visible where other joints fall on it (an arm's
    root seen end-on behind the body's other roots)."""
    hl = set(int(i) for i in (highlight if highlight is not None else ()))
    bones = [(int(p), j) for j, p in enumerate(parents) if p >= 0 and visible[j] and visible[p]]
    joints = [j for j in range(len(parents)) if visible[j]]
    radius = {j: scale * (HIGHLIGHT_RADIUS if j in hl else JOINT_RADIUS) for j in joints}
    half, outline = scale * BONE_HALF_WIDTH, scale * OUTLINE
    lit_bones = [(p, j) for p, j in bones if p in hl and j in hl]
    prims = [("bar", screen[p], screen[j], half + outline, OUTLINE_COLOR) for p, j in bones]
    prims += [("disc", screen[j], screen[j], radius[j] + outline, OUTLINE_COLOR) for j in joints]
    prims += [("bar", screen[p], screen[j], half, BONE_COLOR) for p, j in bones if (p, j) not in lit_bones]
    prims += [("disc", screen[j], screen[j], radius[j], JOINT_COLOR) for j in joints if j not in hl]
    prims += [("bar", screen[p], screen[j], half, HIGHLIGHT_COLOR) for p, j in lit_bones]
    prims += [("disc", screen[j], screen[j], radius[j], HIGHLIGHT_COLOR) for j in joints if j in hl]
    return prims


def overlay_vertices(prims: list) -> np.ndarray:
    """Triangles for the GL overlay: (N, 8) float32 rows (x, y, local u, v, r, g, b, a), two
    triangles per primitive, in the primitives' order (one vectorised pass: an overlay of a few
    hundred bones costs a fraction of a millisecond)."""
    if not prims:
        return np.zeros((0, 8), np.float32)
    a = np.array([p[1] for p in prims], np.float64).reshape(-1, 2)
    b = np.array([p[2] for p in prims], np.float64).reshape(-1, 2)
    size = np.array([p[3] for p in prims], np.float64)
    rgb = np.array([p[4] for p in prims], np.float64).reshape(-1, 3)
    disc = np.array([p[0] == "disc" for p in prims])
    # Bars: a quad of half-width ``size`` along a→b (any direction when a = b).
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    d = np.where(length[:, None] > 1e-9, d / np.maximum(length, 1e-300)[:, None], np.array([1.0, 0.0]))
    nrm = np.stack([-d[:, 1], d[:, 0]], axis=1) * size[:, None]
    bar = np.stack([a - nrm, a + nrm, b + nrm, b - nrm], axis=1)                 # (P, 4, 2)
    # Discs: the square around the centre, corners carrying their local coordinate.
    corners = np.array([(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)])
    square = a[:, None, :] + corners[None] * size[:, None, None]
    quad = np.where(disc[:, None, None], square, bar)
    local = np.where(disc[:, None, None], corners[None], 0.0)
    order = np.array([0, 1, 2, 0, 2, 3])
    out = np.empty((len(prims), 6, 8), np.float32)
    out[:, :, 0:2] = quad[:, order]
    out[:, :, 2:4] = np.broadcast_to(local, quad.shape)[:, order]
    out[:, :, 4:7] = rgb[:, None, :]
    out[:, :, 7] = 1.0
    return out.reshape(-1, 8)


def draw_overlay(img: np.ndarray, prims: list) -> None:
    """Software twin of the GL overlay, in place on img (H, W, 3) float32."""
    for kind, a, b, hw, rgb in prims:
        _raster_segment(img, a, a if kind == "disc" else b, hw, rgb)


def _raster_segment(img, a, b, hw, rgb):
    h, w = img.shape[:2]
    a, b = np.asarray(a, float), np.asarray(b, float)
    x0, x1 = int(max(np.floor(min(a[0], b[0]) - hw), 0)), int(min(np.ceil(max(a[0], b[0]) + hw), w))
    y0, y1 = int(max(np.floor(min(a[1], b[1]) - hw), 0)), int(min(np.ceil(max(a[1], b[1]) + hw), h))
    if x0 >= x1 or y0 >= y1:
        return
    px = np.arange(x0, x1) + 0.5
    py = np.arange(y0, y1) + 0.5
    gx, gy = np.meshgrid(px, py)
    d = b - a
    dd = float(d @ d)
    if dd < 1e-12:
        dist2 = (gx - a[0]) ** 2 + (gy - a[1]) ** 2
    else:
        # The GL bar has flat ends: only pixels whose foot point lies on the segment count.
        t = ((gx - a[0]) * d[0] + (gy - a[1]) * d[1]) / dd
        inside = (t >= 0.0) & (t <= 1.0)
        dist2 = np.where(inside, ((gx - a[0]) * d[1] - (gy - a[1]) * d[0]) ** 2 / dd, np.inf)
    img[y0:y1, x0:x1][dist2 <= hw * hw] = rgb


def rasterize(img: np.ndarray, screen: np.ndarray, depth: np.ndarray, colors: np.ndarray,
              triangles: np.ndarray, chunk_pixels: int = 1 << 21) -> None:
    """Pure-numpy z-buffered triangle rasterizer, in place on img (H, W, 3) float32.

    screen : (V, 2) pixel positions; depth : (V,) NDC z (smaller is nearer); colors : (V, 3)
    per-vertex lit colours, interpolated across each triangle (Gouraud); triangles : (T, 3).
    Triangles are grouped by bounding-box size so each group is one vectorised pass over a
    k x k pixel window per triangle."""
    h, w = img.shape[:2]
    if len(triangles) == 0:
        return
    tri = triangles
    sx, sy = screen[:, 0].astype(np.float32), screen[:, 1].astype(np.float32)
    tx, ty = sx[tri], sy[tri]
    x0 = np.clip(np.ceil(tx.min(1) - 0.5), 0, w).astype(np.int32)
    x1 = np.clip(np.floor(tx.max(1) - 0.5), -1, w - 1).astype(np.int32)
    y0 = np.clip(np.ceil(ty.min(1) - 0.5), 0, h).astype(np.int32)
    y1 = np.clip(np.floor(ty.max(1) - 0.5), -1, h - 1).astype(np.int32)
    area = (tx[:, 1] - tx[:, 0]) * (ty[:, 2] - ty[:, 0]) - (tx[:, 2] - tx[:, 0]) * (ty[:, 1] - ty[:, 0])
    keep = (x1 >= x0) & (y1 >= y0) & (np.abs(area) > 1e-12)
    idx = np.nonzero(keep)[0]
    if len(idx) == 0:
        return
    size = np.maximum(x1[idx] - x0[idx], y1[idx] - y0[idx]) + 1
    tier = np.ceil(np.log2(np.maximum(size, 1))).astype(np.int32)
    pix_all, z_all, c_all = [], [], []
    for t in np.unique(tier):
        k = 1 << int(t)
        ids = idx[tier == t]
        oy, ox = np.divmod(np.arange(k * k, dtype=np.int32), k)
        step = max(1, chunk_pixels // (k * k))
        for s in range(0, len(ids), step):
            c = ids[s:s + step]
            px = x0[c, None] + ox[None, :]
            py = y0[c, None] + oy[None, :]
            fx = px.astype(np.float32) + 0.5
            fy = py.astype(np.float32) + 0.5
            ax, ay = tx[c], ty[c]
            inv = (1.0 / area[c])[:, None]
            # Barycentric weights from edge functions, normalised by the signed area so both
            # windings count as inside.
            b0 = ((ax[:, 1, None] - fx) * (ay[:, 2, None] - fy) - (ax[:, 2, None] - fx) * (ay[:, 1, None] - fy)) * inv
            b1 = ((ax[:, 2, None] - fx) * (ay[:, 0, None] - fy) - (ax[:, 0, None] - fx) * (ay[:, 2, None] - fy)) * inv
            b2 = 1.0 - b0 - b1
            m = (px <= x1[c, None]) & (py <= y1[c, None]) & (b0 >= 0) & (b1 >= 0) & (b2 >= 0)
            r, q = np.nonzero(m)
            if len(r) == 0:
                continue
            vt = tri[c[r]]
            w0, w1, w2 = b0[r, q], b1[r, q], b2[r, q]
            z_all.append(w0 * depth[vt[:, 0]] + w1 * depth[vt[:, 1]] + w2 * depth[vt[:, 2]])
            c_all.append(w0[:, None] * colors[vt[:, 0]] + w1[:, None] * colors[vt[:, 1]]
                         + w2[:, None] * colors[vt[:, 2]])
            pix_all.append(py[r, q].astype(np.int64) * w + px[r, q])
    if not pix_all:
        return
    pix = np.concatenate(pix_all)
    z = np.concatenate(z_all)
    col = np.concatenate(c_all)
    inside = (z >= -1.0) & (z <= 1.0)
    pix, z, col = pix[inside], z[inside], col[inside]
    order = np.lexsort((z, pix))
    pix, col = pix[order], col[order]
    first = np.ones(len(pix), bool)
    first[1:] = pix[1:] != pix[:-1]
    img.reshape(-1, 3)[pix[first]] = col[first]


def software_frame(width, height, v, n, t, c, camera, prims) -> np.ndarray:
    """The whole frame in numpy: background, z-buffered mesh, overlay -> (H, W, 3) uint8."""
    img = background(width, height)
    if len(t):
        screen, depth = camera.project(v, width, height, return_depth=True)
        base = c if c is not None else np.asarray(MESH_COLOR, np.float32)
        lit = shade(n, base, camera.view_direction, camera.up)
        # Triangles touching a point behind the eye are dropped rather than clipped.
        bad = ~np.isfinite(depth)
        tt = t[~np.any(bad[t], axis=1)] if bad.any() else t
        rasterize(img, np.nan_to_num(screen), np.nan_to_num(depth, nan=2.0), lit, tt)
    draw_overlay(img, prims)
    return (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


@functools.lru_cache(maxsize=8)
def _font(px: int):
    from PIL import ImageFont
    try:
        return ImageFont.load_default(size=px)
    except (TypeError, ValueError, OSError, ImportError):
        # Pillow without FreeType has only its fixed bitmap font.
        return ImageFont.load_default()


def text_font_px(height: int) -> int:
    """Font size in pixels for a frame ``height`` pixels tall: readable at 240, not huge at 1080."""
    return int(np.clip(round(height / 32), 10, 28))


def text_patch(text: str, width: int, height: int) -> np.ndarray | None:
    """The text box for a (height, width) frame: opaque (h, w, 3) uint8, one row of text per
    line of ``text``, cropped to fit inside the frame's margins; None when there is no text or
    no room. Both backends paste this same patch, so text looks identical on each."""
    lines = [ln.replace("\t", "    ").rstrip() for ln in str(text).splitlines()]
    while lines and not lines[-1]:
        lines.pop()
    max_w, max_h = width - 2 * TEXT_MARGIN, height - 2 * TEXT_MARGIN
    if not lines or max_w < 1 or max_h < 1:
        return None
    from PIL import Image, ImageDraw
    font = _font(text_font_px(height))
    if not hasattr(font, "getmetrics"):  # the bitmap font encodes text as Latin-1
        lines = [ln.encode("latin-1", "replace").decode("latin-1") for ln in lines]
    # Line height from fixed glyphs, so the box does not jump as the digits change.
    line_h = int(font.getbbox("Ag|")[3]) + 2
    w = int(np.ceil(max(font.getlength(ln) for ln in lines))) + 2 * TEXT_PAD
    h = line_h * len(lines) + 2 * TEXT_PAD - 1
    im = Image.new("RGB", (min(w, max_w), min(h, max_h)), TEXT_BOX_COLOR)
    draw = ImageDraw.Draw(im)
    for i, ln in enumerate(lines):
        draw.text((TEXT_PAD, TEXT_PAD + i * line_h), ln, font=font, fill=TEXT_COLOR)
    return np.asarray(im)


def text_origin(patch: np.ndarray, height: int) -> tuple[int, int]:
    """Image column and row of the patch's top-left pixel: the bottom-left corner of the frame."""
    return TEXT_MARGIN, height - TEXT_MARGIN - patch.shape[0]


def paste_text(img: np.ndarray, patch: np.ndarray | None) -> np.ndarray:
    """The software twin of the GL text blit, in place on img (H, W, 3) uint8; returns img."""
    if patch is not None:
        x0, y0 = text_origin(patch, img.shape[0])
        img[y0:y0 + patch.shape[0], x0:x0 + patch.shape[1]] = patch
    return img
