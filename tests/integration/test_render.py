"""Render system: offscreen EGL frames, the software fallback, the camera, GIF output.

GL tests fail (not skip) when no EGL context can be made: the project promises one on any
machine with the system packages of the README, and a silent skip would hide a broken install.
"""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from PIL import Image

from animesh.app.gif import contact_sheet, write_gif, write_png
from animesh.systems.render import shaders as rs
from animesh.systems.render.renderer import Camera, Renderer

W, H = 320, 240


def _sphere(radius=1.0, centre=(0.0, 0.0, 0.0), subdivisions=4):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    m.apply_translation(centre)
    return (m.vertices.astype(np.float32), m.vertex_normals.astype(np.float32),
            m.faces.astype(np.int32))


def _camera():
    # Fixed by hand (not by framing) so the expected positions below do not come from code
    # under test: a unit sphere at the origin seen from +z at distance 4.
    return Camera(eye=(0.0, 0.0, 4.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov_deg=40.0)


def _background(renderer):
    v, n, t = _sphere()
    return renderer.render(v, n, t[:0], camera=_camera()).astype(int)


def _mask(img, bg, tol=12):
    return np.abs(img.astype(int) - bg).max(axis=2) > tol


@pytest.fixture(scope="module")
def gl():
    r = Renderer(W, H, headless=True)
    if not r.available:
        pytest.fail(f"no offscreen OpenGL context: {r.why_not}")
    yield r
    r.close()


@pytest.fixture(scope="module")
def soft():
    return Renderer(W, H, software=True)


@pytest.mark.gl
def test_egl_context_reports_renderer(gl):
    info = gl.gl_info()
    assert gl.backend == "egl"
    assert info["renderer"] and info["version"][0].isdigit()
    major = int(info["version"].split(".")[0])
    assert major >= 3


@pytest.mark.gl
def test_sphere_is_drawn_centred_and_shaded(gl):
    v, n, t = _sphere()
    img = gl.render(v, n, t, camera=_camera())
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    m = _mask(img, _background(gl))
    # Projected radius of a unit sphere at distance 4 with 40 deg vertical fov.
    r_px = H / 2 / np.tan(np.radians(20)) * np.tan(np.arcsin(1 / 4))
    assert abs(m.sum() - np.pi * r_px ** 2) < 0.05 * np.pi * r_px ** 2
    ys, xs = np.nonzero(m)
    assert abs(xs.mean() + 0.5 - W / 2) < 2 and abs(ys.mean() + 0.5 - H / 2) < 2
    lum = img.astype(float).mean(axis=2)
    yy, xx = np.mgrid[:H, :W]
    rr = np.hypot(xx + 0.5 - W / 2, yy + 0.5 - H / 2) / r_px
    # The light comes from the camera side: the middle faces it, the rim is grazing.
    assert lum[(rr < 0.3) & m].mean() > lum[(rr > 0.85) & m].mean() + 40
    # ... and from above-left, so the upper-left quarter outshines the lower-right one.
    ul = m & (xx < W / 2) & (yy < H / 2)
    lr = m & (xx > W / 2) & (yy > H / 2)
    assert lum[ul].mean() > lum[lr].mean() + 15


@pytest.mark.gl
def test_vertex_updates_move_the_image(gl):
    v, n, t = _sphere(radius=0.5)
    bg = _background(gl)
    cam = _camera()
    xs = []
    for dx in (-0.8, 0.0, 0.8):
        img = gl.render(v + np.float32([dx, 0, 0]), n, t, camera=cam)
        xs.append(np.nonzero(_mask(img, bg))[1].mean())
    assert xs[0] < xs[1] - 20 and xs[2] > xs[1] + 20
    # A mesh with more vertices than the buffers hold must still draw (buffers regrow).
    v2, n2, t2 = _sphere(radius=0.5, subdivisions=5)
    img = gl.render(v2, n2, t2, camera=cam)
    assert abs(np.nonzero(_mask(img, bg))[1].mean() - xs[1]) < 2


def _skeleton():
    # Entirely inside the unit sphere: visible only because bones ignore the depth test.
    jp = np.array([[0.0, -0.6, 0.0], [0.0, 0.0, 0.0], [0.5, 0.45, 0.0]])
    return jp, np.array([-1, 0, 1], np.int16)


def _near(img, xy, rgb, radius=1):
    x, y = int(xy[0]), int(xy[1])
    patch = img[y - radius:y + radius + 1, x - radius:x + radius + 1].reshape(-1, 3).astype(int)
    target = np.round(np.asarray(rgb) * 255).astype(int)
    return np.abs(patch - target).max(axis=1).min() <= 6


@pytest.mark.parametrize("which", [pytest.param("gl", marks=pytest.mark.gl), "soft"])
def test_skeleton_drawn_through_the_mesh(which, request):
    r = request.getfixturevalue(which)
    v, n, t = _sphere()
    jp, par = _skeleton()
    cam = _camera()
    img = r.render(v, n, t, jp, par, cam, highlight_joints=[2])
    px = cam.project(jp, W, H)
    # Joint 1 sits at the origin, which the camera looks at: the image centre.
    assert np.allclose(px[1], (W / 2, H / 2), atol=1e-6)
    assert _near(img, px[0], rs.JOINT_COLOR) and _near(img, px[1], rs.JOINT_COLOR)
    assert _near(img, px[2], rs.HIGHLIGHT_COLOR)
    for a, b in ((0, 1), (1, 2)):
        assert _near(img, 0.5 * (px[a] + px[b]), rs.BONE_COLOR)
    # Far from the bones the sphere's own shading is untouched.
    assert not _near(img, (W / 2 - 40, H / 2 + 30), rs.BONE_COLOR, radius=3)


@pytest.mark.parametrize("which", [pytest.param("gl", marks=pytest.mark.gl), "soft"])
def test_a_highlighted_joint_shows_over_the_joints_that_fall_on_it(which, request):
    # Joint 3 (not highlighted, drawn after joint 2) lies straight behind joint 2 along the
    # view: on screen its disc covers joint 2's centre unless the highlight is filled last.
    r = request.getfixturevalue(which)
    v, n, t = _sphere()
    eye, j2 = np.array([0.0, 0.0, 4.0]), np.array([0.5, 0.45, 0.0])
    jp = np.array([[0.0, -0.6, 0.0], [0.0, 0.0, 0.0], j2, eye + 1.1 * (j2 - eye)])
    par = np.array([-1, 0, 1, 1], np.int16)
    cam = _camera()
    px = cam.project(jp, W, H)
    assert np.linalg.norm(px[3] - px[2]) < 2.0
    img = r.render(v, n, t[:0], jp, par, cam, highlight_joints=[1, 2])
    assert _near(img, px[2], rs.HIGHLIGHT_COLOR, radius=0)
    assert _near(img, 0.5 * (px[1] + px[2]), rs.HIGHLIGHT_COLOR, radius=0)
    assert _near(img, px[0], rs.JOINT_COLOR)


@pytest.mark.gl
def test_software_fallback_matches_gl_silhouette(gl, soft):
    v, n, t = _sphere(radius=0.7, centre=(0.4, -0.2, 0.3))
    box = trimesh.creation.box(extents=(0.6, 1.2, 0.6))
    box.apply_translation((-0.9, 0.3, -0.5))
    vb, nb, tb = (box.vertices.astype(np.float32), box.vertex_normals.astype(np.float32),
                  box.faces.astype(np.int32))
    vv = np.concatenate([v, vb]).astype(np.float32)
    nn = np.concatenate([n, nb]).astype(np.float32)
    tt = np.concatenate([t, tb + len(v)]).astype(np.int32)
    cam = _camera().orbit(25, -15)
    a = gl.render(vv, nn, tt, camera=cam)
    b = soft.render(vv, nn, tt, camera=cam)
    ma, mb = _mask(a, _background(gl)), _mask(b, _background(soft))
    iou = (ma & mb).sum() / (ma | mb).sum()
    assert iou > 0.95, iou
    # Same lighting formula: mean colour over the shared silhouette agrees.
    both = ma & mb
    assert np.abs(a[both].mean(0) - b[both].mean(0)).max() < 8


def test_software_path_when_no_display_is_required(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    r = Renderer(W, H, headless=False)
    assert not r.available and r.backend == "software"
    assert "display" in r.why_not and r.gl_info()["reason"] == r.why_not
    assert r.open_window("x") is False
    v, n, t = _sphere()
    img = r.render(v, n, t, camera=_camera())
    assert _mask(img, _background(r)).sum() > 1000


def test_camera_project_and_framing():
    cam = _camera()
    # Hand-computed: a point 1 unit right of the target, at distance 4 with 40 deg vertical fov
    # and 4:3, lands tan-scaled right of centre; a point behind the eye is NaN.
    f = 1 / np.tan(np.radians(20))
    px = cam.project([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 10.0]], W, H)
    assert np.allclose(px[0], (W / 2 + f / (W / H) * 0.25 * W / 2, H / 2))
    assert np.allclose(px[1], (W / 2, H / 2 - f * 0.25 * H / 2))
    assert np.all(np.isnan(px[2]))
    assert np.allclose(cam.view_direction, (0, 0, -1)) and np.allclose(cam.up, (0, 1, 0))
    # Framing keeps every point inside the image, and the box's extent fills a good part of it.
    rng = np.random.default_rng(3)
    for view in ((0, 0, -1), (1, -0.5, 0.2), (0, -1, 0)):
        pts = rng.normal(size=(200, 3)) * (3, 1, 0.5) + (5, -2, 1)
        c = Camera.framing(pts, view_dir=view, aspect=W / H)
        assert np.allclose(c.view_direction, np.asarray(view) / np.linalg.norm(view))
        q = c.project(pts, W, H)
        assert np.all((q >= 0) & (q <= (W, H)))
        span = q.max(0) - q.min(0)
        assert span[0] > 0.4 * W or span[1] > 0.4 * H


def test_camera_rejects_degenerate_input():
    from animesh.engine.errors import UserError
    with pytest.raises(UserError):
        Camera(eye=(0, 0, 0), target=(0, 0, 0))
    with pytest.raises(UserError):
        Camera.framing(np.zeros((0, 3)))


def test_render_rejects_bad_arrays(soft):
    from animesh.engine.errors import UserError
    v, n, t = _sphere()
    with pytest.raises(UserError, match="out of range"):
        soft.render(v, n, t + len(v), camera=_camera())
    with pytest.raises(UserError, match="normals"):
        soft.render(v, n[:-1], t, camera=_camera())


def test_write_gif_roundtrip(tmp_path):
    frames = []
    for i in range(31):
        f = np.zeros((48, 64, 3), np.uint8)
        f[:, :, 2] = 40
        f[10:20, i:i + 8] = (250, 200, 30)
        frames.append(f)
    path = write_gif(tmp_path / "sub" / "a.gif", frames, fps=30)
    assert path.exists() and not list(path.parent.glob(".*tmp"))
    with Image.open(path) as im:
        assert im.format == "GIF" and im.size == (64, 48)
        assert im.n_frames == 31 and im.info.get("loop") == 0
        durations = []
        for k in range(im.n_frames):
            im.seek(k)
            durations.append(im.info["duration"])
            if k == 5:
                got = np.asarray(im.convert("RGB"))
                assert np.abs(got[15, 5 + 3].astype(int) - (250, 200, 30)).max() < 12
                assert np.abs(got[15, 30].astype(int) - (0, 0, 40)).max() < 12
    # 31 frames at 30 fps last 31/30 s.
    assert abs(sum(durations) - 1033) <= 10


def test_gif_bad_frames_and_atomic_replace(tmp_path):
    from animesh.engine.errors import UserError
    path = tmp_path / "b.gif"
    good = [np.zeros((8, 8, 3), np.uint8), np.full((8, 8, 3), 255, np.uint8)]
    write_gif(path, good)
    before = path.read_bytes()
    with pytest.raises(UserError, match="frame 1"):
        write_gif(path, [good[0], np.zeros((9, 8, 3), np.uint8)])
    with pytest.raises(UserError):
        write_gif(path, [])
    assert path.read_bytes() == before


def test_contact_sheet_layout(tmp_path):
    frames = [np.full((10, 20, 3), 40 * i, np.uint8) for i in range(5)]
    sheet = contact_sheet(frames, cols=3, pad=2)
    assert sheet.shape == (2 * 12 + 2, 3 * 22 + 2, 3)
    assert (sheet[2 + 12 + 5, 2 + 22 + 10] == 40 * 4).all()  # frame 4: row 1, column 1
    p = write_png(tmp_path / "s.png", sheet)
    with Image.open(p) as im:
        assert im.size == (68, 26)


# ---- text over the frame ---------------------------------------------------------------------
TEXT_RGB = (230, 230, 210)  # the promised text colour, light on a dark box


def _text_diff(r, text):
    v, n, t = _sphere()
    jp, par = _skeleton()
    plain = r.render(v, n, t, jp, par, _camera())
    lettered = r.render(v, n, t, jp, par, _camera(), text=text)
    return plain, lettered, np.abs(plain.astype(int) - lettered).max(axis=2) > 0


@pytest.mark.parametrize("which", [pytest.param("gl", marks=pytest.mark.gl), "soft"])
def test_text_changes_only_the_bottom_left_corner(which, request):
    r = request.getfixturevalue(which)
    plain, lettered, diff = _text_diff(r, "t 1.25 s  tick 0.61 ms")
    ys, xs = np.nonzero(diff)
    assert len(ys) > 500
    # A short line sits in the bottom-left corner: left 60 %, bottom 20 % of the frame.
    assert xs.max() < 0.6 * W and ys.min() > 0.8 * H
    # Light glyphs on a dark box: both colours are there.
    region = lettered[ys.min():ys.max() + 1, xs.min():xs.max() + 1].reshape(-1, 3).astype(int)
    light = (np.abs(region - TEXT_RGB).max(axis=1) < 40).sum()
    dark = (region.max(axis=1) < 30).sum()
    assert light > 40 and dark > 0.5 * len(region)
    # Everything else, including the sphere and skeleton, is untouched.
    assert np.array_equal(plain[~diff], lettered[~diff])


@pytest.mark.parametrize("which", [pytest.param("gl", marks=pytest.mark.gl), "soft"])
def test_more_lines_make_a_taller_box_and_empty_text_draws_nothing(which, request):
    r = request.getfixturevalue(which)
    one = np.nonzero(_text_diff(r, "one line")[2])[0]
    two = np.nonzero(_text_diff(r, "one line\nand another")[2])[0]
    assert one.max() == two.max()  # both sit on the same bottom margin ...
    assert (two.max() - two.min()) > 1.6 * (one.max() - one.min())  # ... the second stacks on top
    assert not _text_diff(r, "")[2].any()
    assert not _text_diff(r, "\n\n")[2].any()


@pytest.mark.gl
def test_text_looks_the_same_on_gl_and_software(gl, soft):
    _, a, da = _text_diff(gl, "latency p99 1.20 ms")
    _, b, db = _text_diff(soft, "latency p99 1.20 ms")
    assert np.array_equal(da, db)
    assert np.array_equal(a[da], b[db])


def test_text_longer_than_the_frame_is_cropped_and_bad_text_refused():
    from animesh.engine.errors import UserError
    small = Renderer(64, 48, software=True)
    v, n, t = _sphere()
    plain = small.render(v, n, t, camera=_camera())
    long = small.render(v, n, t, camera=_camera(), text="x" * 400 + "\n" * 30 + "y")
    diff = np.abs(plain.astype(int) - long).max(axis=2) > 0
    ys, xs = np.nonzero(diff)
    # Cropped inside a small margin on every side instead of failing or wrapping the frame.
    assert diff.any() and xs.min() >= 2 and ys.min() >= 2 and xs.max() <= 61 and ys.max() <= 45
    tiny = Renderer(8, 8, software=True)
    assert tiny.render(v, n, t, camera=_camera(), text="no room").shape == (8, 8, 3)
    with pytest.raises(UserError, match="text"):
        small.render(v, n, t, camera=_camera(), text=12)


# ---- screenshots -----------------------------------------------------------------------------
@pytest.mark.parametrize("which", [pytest.param("gl", marks=pytest.mark.gl), "soft"])
def test_screenshot_is_the_last_frame_with_its_text(which, request):
    r = request.getfixturevalue(which)
    v, n, t = _sphere()
    shown = r.render(v, n, t, camera=_camera(), text="shown")
    assert np.array_equal(r.screenshot(), shown)
    if r.available:  # GL: also after a frame drawn for a window, without readback
        assert r.render(v + np.float32([0.5, 0, 0]), n, t, camera=_camera(), readback=False,
                        text="shown") is None
        moved = r.screenshot()
        assert moved.shape == (H, W, 3)
        ys, xs = np.nonzero(_mask(moved, _background(r)))
        assert xs.mean() > W / 2 + 15  # the moved sphere, not the earlier frame


def test_screenshot_before_any_frame_is_a_clear_error():
    from animesh.engine.errors import UserError
    with pytest.raises(UserError, match="nothing has been rendered"):
        Renderer(W, H, software=True).screenshot()


@pytest.mark.gl
def test_demo_frames_carry_the_telemetry_line_unless_told_not_to(tmp_path, run_cli):
    frames = {}
    for flag in ("", "--no-overlay"):
        out = tmp_path / (flag or "overlay")
        rc, so, se = run_cli("demo", "--headless", "--seconds", "0", "--size", "240x180", "--vertices", "2000",
                             "--out", out, *([flag] if flag else []), timeout=120)
        assert rc == 0, se
        with Image.open(out / "demo.gif") as im:
            im.seek(5)
            frames[flag] = np.asarray(im.convert("RGB")).astype(int)
    light = [(np.abs(frames[f][-24:] - TEXT_RGB).max(axis=2) < 40).sum() for f in ("", "--no-overlay")]
    assert light[0] > 30 and light[1] == 0
    # Same engine time, same pose: the frames differ only where the line is (the GIF palettes
    # differ a little, hence the tolerance).
    ys, _ = np.nonzero(np.abs(frames[""] - frames["--no-overlay"]).max(axis=2) > 60)
    assert len(ys) > 30 and ys.min() >= 180 - 24  # a strip along the bottom edge
