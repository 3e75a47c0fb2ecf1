"""`animesh demo` with a display opens a real window (under Xvfb, a virtual X server)."""
import json
import os
import shutil
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.gl


@pytest.fixture
def xvfb():
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.fail("Xvfb is not installed: `bash setup.sh --test` installs it")
    display = f":{90 + os.getpid() % 500}"
    proc = subprocess.Popen([exe, display, "-screen", "0", "800x600x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    lock = f"/tmp/.X{display[1:]}-lock"
    for _ in range(100):
        if os.path.exists(lock) or proc.poll() is not None:
            break
        time.sleep(0.05)
    time.sleep(0.2)
    yield display
    proc.terminate()
    proc.wait(5)


def test_demo_opens_a_window_and_animates(xvfb, tmp_path):
    env = dict(os.environ, DISPLAY=xvfb)
    env.pop("ANIMESH_HEADLESS", None)
    r = subprocess.run([sys.executable, "-m", "scenes.cli", "demo", "--seconds", "1.5", "--out", str(tmp_path),
                        "--vertices", "4000"], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "in a window" in r.stdout
    tel = json.loads((tmp_path / "telemetry.json").read_text())
    assert tel["backend"] == "window"
    assert tel["frames_rendered"] >= 5
    assert tel["source"]["frames"] > 0  # the walk was ingested while the window showed it
    assert not (tmp_path / "demo.gif").exists()
