"""Shared fixtures: the test data folder, the CMU walk, a small squid, and ``run_cli``."""
from __future__ import annotations

import copy
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

TESTS_DIR = Path(__file__).resolve().parent
REPO_ROOT = TESTS_DIR.parent
DATA_DIR = TESTS_DIR / "data"
WALK_BVH = REPO_ROOT / "scenes" / "data" / "cmu_12_01_walk.bvh"  # the built-in walk, not copied into tests/data


# One set of Hypothesis settings for every run, with or without CI: the properties run on a
# fixed sequence of examples (a result must not hinge on which random examples a run draws), and
# nothing in them is timed (no per-example deadline, no too-slow health check), so a busy machine
# gives the same verdict as an idle one. To draw fresh examples on purpose:
#     .venv/bin/python -m pytest --hypothesis-profile=explore ...
settings.register_profile("animesh", derandomize=True, database=None, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("explore", parent=settings.get_profile("animesh"), derandomize=False)
settings.load_profile("animesh")


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """``tests/data`` (absolute)."""
    return DATA_DIR


@pytest.fixture(scope="session")
def walk_path() -> Path:
    """The CMU 12_01 walk (31 joints + End Sites, 524 frames at 120 Hz)."""
    return WALK_BVH


@pytest.fixture(scope="session")
def _walk_clip_cached():
    from animesh.devices.bvh import read_bvh
    return read_bvh(WALK_BVH)


@pytest.fixture()
def walk_clip(_walk_clip_cached):
    """A fresh copy of the CMU walk Clip (tests may mutate it)."""
    return copy.deepcopy(_walk_clip_cached)


@pytest.fixture(scope="session")
def _squid_cached():
    from animesh.scenes.squid import build_squid
    return build_squid(2000)


@pytest.fixture()
def small_squid(_squid_cached):
    """A fresh copy of ``build_squid(2000)`` (binding mutates a Character)."""
    return copy.deepcopy(_squid_cached)


def _cli(*args, timeout: float = 120, cwd=None):
    env = dict(os.environ)
    env.pop("ANIMESH_DEBUG", None)  # the user's view: one line, never a traceback
    proc = subprocess.run([sys.executable, "-m", "animesh.app.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=str(cwd or REPO_ROOT), env=env)
    return proc.returncode, proc.stdout, proc.stderr


@pytest.fixture(scope="session")
def run_cli():
    """``run_cli(*args, timeout=120, cwd=None) -> (rc, stdout, stderr)`` of
    ``python -m animesh.app.cli ARGS`` run with this interpreter in the repository root."""
    return _cli


@pytest.fixture
def xvfb(request):
    """A virtual X display (Xvfb) for window tests; yields its DISPLAY name. The screen is
    800x600x24 unless the test asks for another through indirect parametrisation
    (``@pytest.mark.parametrize("xvfb", ["1400x900x24"], indirect=True)``)."""
    screen = getattr(request, "param", "800x600x24")
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.fail("Xvfb is not installed: `bash setup.sh --test` installs it")
    n = 90 + os.getpid() % 800
    while os.path.exists(f"/tmp/.X{n}-lock") or os.path.exists(f"/tmp/.X11-unix/X{n}"):  # held by another
        n += 1
    display = f":{n}"
    proc = subprocess.Popen([exe, display, "-screen", "0", screen, "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # Ready when a client can open it, as the renderer will (the lock file and the socket
    # appear before the server answers).
    from animesh.systems.render.gl import display_available
    deadline = time.monotonic() + 20.0
    while True:
        if proc.poll() is not None:
            pytest.fail(f"Xvfb {display} did not start (exit {proc.returncode})")
        saved = os.environ.get("DISPLAY")
        os.environ["DISPLAY"] = display
        try:
            ok, why = display_available()
        finally:
            if saved is None:
                os.environ.pop("DISPLAY", None)
            else:
                os.environ["DISPLAY"] = saved
        if ok:
            break
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"Xvfb {display} could not be opened within 20 s: {why}")
        time.sleep(0.05)
    yield display
    proc.terminate()
    proc.wait(5)


@pytest.fixture()
def studio(xvfb, tmp_path):
    """Starts the studio on the test's X display: ``studio(*args, **kw)`` is a
    :class:`animesh.benchmarks.xdrive.StudioRun` in ``tmp_path``; every one started is closed
    after the test."""
    from animesh.benchmarks.xdrive import StudioRun
    runs = []

    def start(*args, **kw):
        r = StudioRun(xvfb, tmp_path, *args, **kw)
        runs.append(r)
        return r
    yield start
    for r in runs:
        r.close()
