"""The audience page in a real headless Chromium (Debian's chromium package, driven by
Playwright's driver; WebGL through SwiftShader): it shows the creature, the creature moves,
an edit made while the page is open reaches it, twenty pages keep moving, garbage clients and
a restarted server do not stop it. Screenshots are kept in the test's tmp_path."""
from __future__ import annotations

import json
import socket
import time

import numpy as np
import pytest
from PIL import Image

from animesh.app.audience.server import vendor_missing
from animesh.benchmarks.audience_rig import LiveRig, chromium_path, launch_chromium, squid_session

playwright_api = pytest.importorskip("playwright.sync_api", reason="Playwright for Python is not installed "
                                     "(pip install -e '.[test]')")
pytestmark = [pytest.mark.browser, pytest.mark.network, pytest.mark.slow,
              pytest.mark.skipif(chromium_path() is None,
                                 reason="Debian's chromium is not installed (apt-get install chromium)"),
              pytest.mark.skipif(bool(vendor_missing()), reason="three.js is not vendored (./setup.sh with npm)")]
WAIT_MS = 240_000  # SwiftShader on a loaded machine draws a few frames a second at worst
BACKGROUND = np.array([0x12, 0x14, 0x1C])
STATE = "window.__audience"


@pytest.fixture(scope="module")
def browser():
    with playwright_api.sync_playwright() as p:
        b = launch_chromium(p)
        yield b
        b.close()


@pytest.fixture()
def rig():
    r = LiveRig(squid_session(2000)).start()
    yield r
    r.stop()
    assert r.error is None, r.error


def open_page(browser, url: str, size=(480, 360)):
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    page.set_default_timeout(WAIT_MS)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.errors = errors
    return page


def wait_drawn(page, more_than: int = 0, generation: int | None = None):
    cond = f"{STATE} && {STATE}.drawn > {more_than}"
    if generation is not None:
        cond += f" && {STATE}.generation >= {generation}"
    page.wait_for_function(cond, timeout=WAIT_MS)
    return page.evaluate(f"({{drawn: {STATE}.drawn, tick: {STATE}.tick, generation: {STATE}.generation, "
                         f"bones: {STATE}.bones, connects: {STATE}.connects}})")


def shot(page, path) -> np.ndarray:
    page.screenshot(path=str(path))
    return np.asarray(Image.open(path).convert("RGB"), np.int16)


def creature_pixels(img: np.ndarray) -> int:
    """Pixels that are neither the page's background nor the caption's corner."""
    h, w, _ = img.shape
    body = img[: int(h * 0.85)]
    return int(np.sum(np.abs(body - BACKGROUND).max(axis=-1) > 24))


def moved_pixels(a: np.ndarray, b: np.ndarray) -> int:
    return int(np.sum(np.abs(a - b).max(axis=-1) > 24))


def test_the_page_shows_the_creature_and_it_moves(browser, rig, tmp_path):
    page = open_page(browser, rig.url)
    first = wait_drawn(page, 3)
    a = shot(page, tmp_path / "first.png")
    # half a second of the performance later (ticks at 120 Hz)
    page.wait_for_function(f"{STATE}.tick > {first['tick'] + 60} && {STATE}.drawn > {first['drawn']}", timeout=WAIT_MS)
    b = shot(page, tmp_path / "later.png")
    assert creature_pixels(a) > 0.01 * a.shape[0] * a.shape[1], "the canvas is blank"
    assert moved_pixels(a, b) > 100, "the creature did not move between the screenshots"
    caption = page.inner_text("#caption")
    assert rig.session.character.name in caption
    lat = page.evaluate(f"{STATE}.latencies")
    (tmp_path / "latency_ms.json").write_text(json.dumps(lat))
    assert lat and all(np.isfinite(lat))  # each drawn frame's tick → drawn time, from the page's clock
    assert page.errors == []
    page.close()


def test_an_edit_made_while_the_page_is_open_reaches_it(browser, rig, tmp_path):
    page = open_page(browser, rig.url)
    before = wait_drawn(page, 3)
    assert before["bones"] == rig.session.character.skeleton.joint_count
    a = shot(page, tmp_path / "before-edit.png")
    # cut a tentacle the walk does not drive: the driven one goes on moving after the edit
    entry = rig.execute("edit", {"op": "cut", "bone": "arm3_4", "at": 0.5, "time": 0.0})
    assert entry["ok"] and "live_chains_dropped" not in entry["result"], entry
    joints = rig.session.character.skeleton.joint_count
    after = wait_drawn(page, before["drawn"] + 2, generation=before["generation"] + 1)
    assert after["bones"] == joints != before["bones"]
    b = shot(page, tmp_path / "after-edit.png")
    page.wait_for_function(f"{STATE}.tick > {after['tick'] + 60}", timeout=WAIT_MS)
    c = shot(page, tmp_path / "after-edit-later.png")
    assert creature_pixels(b) > 0.01 * b.shape[0] * b.shape[1]
    assert moved_pixels(a, b) > 0 and moved_pixels(b, c) > 100, "the edited creature does not move"
    assert page.errors == []
    page.close()


def test_twenty_pages_at_once_keep_moving(browser, rig, tmp_path):
    ctx = browser.new_context(viewport={"width": 160, "height": 120})
    ctx.set_default_timeout(WAIT_MS)
    pages = [ctx.new_page() for _ in range(20)]
    for p in pages:
        p.goto(rig.url, wait_until="commit")
    seen = [wait_drawn(p, 1) for p in pages]
    assert rig.audience.stats()["connections"] >= 20
    for p, s in zip(pages, seen):
        p.wait_for_function(f"{STATE}.tick > {s['tick']} && {STATE}.drawn > {s['drawn']}", timeout=WAIT_MS)
    pages[-1].screenshot(path=str(tmp_path / "page20.png"))
    ctx.close()


def test_garbage_clients_and_a_restarted_server_leave_the_page_moving(browser, rig, tmp_path):
    page = open_page(browser, rig.url)
    s = wait_drawn(page, 2)
    host, port = "127.0.0.1", rig.audience.port
    junk = []
    for payload in (b"\x16\x03\x01 tls hello?", b"GET /ws HTTP/1.1\r\nHost: x\r\n", b"POST / HTTP/1.1\r\n\r\n" + b"x" * 65536):
        c = socket.create_connection((host, port))
        c.sendall(payload)
        junk.append(c)
    end = time.monotonic() + WAIT_MS / 1e3
    while rig.audience.stats()["bad_requests"] < 2 and time.monotonic() < end:
        time.sleep(0.05)  # the half request is dropped after the open timeout
    assert rig.audience.stats()["bad_requests"] >= 2
    s = wait_drawn(page, s["drawn"] + 2)  # the page went on meanwhile
    rig.restart_server()  # a restarted session: the page finds the new server by itself
    page.wait_for_function(f"{STATE}.connects >= 2 && {STATE}.drawn > {s['drawn'] + 2}", timeout=WAIT_MS)
    shot(page, tmp_path / "after-restart.png")
    for c in junk:
        c.close()
    assert page.errors == []
    page.close()
