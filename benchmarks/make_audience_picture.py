"""docs/img/audience.png: headless Chromium showing the audience page of a live session (the
squid, its left tentacle driven by the CMU walk, one take recorded, a performer's colour).

``python -m animesh.benchmarks.make_audience_picture [OUT.png]``"""
from __future__ import annotations

import sys
import time

from animesh.benchmarks.audience_rig import LiveRig, chromium_path, launch_chromium, squid_session


def main(out: str = "docs/img/audience.png") -> None:
    if chromium_path() is None:
        raise SystemExit("needs Debian's chromium (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    rig = LiveRig(squid_session(24000), performer=("performer 1", (255, 153, 51))).start()
    try:
        rig.execute("record_start")
        time.sleep(1.5)
        rig.execute("record_stop")
        with sync_playwright() as p:
            browser = launch_chromium(p)
            page = browser.new_page(viewport={"width": 800, "height": 500})
            page.set_default_timeout(240_000)
            page.goto(rig.url)
            page.wait_for_function("window.__audience && window.__audience.drawn > 20")
            page.screenshot(path=out)
            browser.close()
    finally:
        rig.stop()
    print(out)


if __name__ == "__main__":
    main(*sys.argv[1:2])
