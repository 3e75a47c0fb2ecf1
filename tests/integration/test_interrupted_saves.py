"""`animesh edit` killed with SIGKILL at any moment: the project it writes is never
torn, and the temporary files of killed saves do not pile up: the next save of the same target
removes them."""
import os
import signal
import subprocess
import sys
import time

import pytest

from animesh.scenes.project import open_project, save_project
from support.project_character import character

OPS = '[{"op": "insert_node", "bone": "j2", "at": 0.5}, {"op": "pose", "bone": "j4", "quat": [0, 0, 0.3, 1]}]'


@pytest.mark.slow
def test_kill_during_edit_never_tears_the_project_and_leaves_no_temp_after_the_next_save(tmp_path):
    src = tmp_path / "p.animesh"
    save_project(src, character())
    ops = tmp_path / "ops.json"
    ops.write_text(OPS)
    out = tmp_path / "q.animesh"
    save_project(out, character())
    argv = [sys.executable, "-m", "animesh.app.cli", "edit", str(src), "--ops", str(ops), "--out", str(out)]
    env = dict(os.environ)
    env.pop("ANIMESH_DEBUG", None)
    # How long a whole edit takes here, then kills spread over it (most land before the save,
    # some inside it).
    t0 = time.monotonic()
    subprocess.run(argv, check=True, env=env, capture_output=True)
    whole = time.monotonic() - t0
    for k in range(12):
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(whole * (0.6 + 0.4 * k / 11))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        open_project(out)  # whole after every kill: the old project or the new one
    subprocess.run(argv, check=True, env=env, capture_output=True)
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []
    ch, log = open_project(out)
    assert len(log.ops) == 2 and "j2_mid" in ch.skeleton.names
