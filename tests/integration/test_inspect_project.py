"""``animesh inspect PROJECT.animesh``: the takes as a short list (where each plays now), the
edit log one line per op, and ``--poses`` writing the project's motion as a session plays it."""
from __future__ import annotations

import json

import numpy as np
import pytest

from animesh.app.session.core import Session, pose_rows
from animesh.app.studio.controller import Studio
from animesh.scenes.project import open_project, save_project
from animesh.systems.editing.log import EditLog

T0 = ",".join(f"tentacle0_{k}" for k in range(12))
A2 = ",".join(f"arm2_{k}" for k in range(9))


@pytest.fixture()
def two_take_project(small_squid, tmp_path):
    """The squid with two takes (on two parts), the second moved 0.5 s later, a cut and a merge."""
    base = tmp_path / "squid.animesh"
    save_project(str(base), small_squid, EditLog(small_squid))
    st = Studio(str(tmp_path / "o"), autosave=False)
    st.open(str(base))
    st.connect_stream("walk")
    t = 0.0
    st.advance(t)
    st.count_in_seconds = 0
    for pairs in ([f"LeftArm,LeftForeArm,LeftHand={T0}"], [f"RightArm,RightForeArm,RightHand={A2}"]):
        assert st.command("bind", {"pairs": pairs})["ok"]
        st.seek(0.0)
        st.record()
        for _ in range(30):
            t += 1 / 30
            st.advance(t)
        assert st.record()["ok"]
    assert st.shift_take("take 2", 0.5)["ok"]
    assert st.cut("tentacle1_6", 0.5)["ok"] and st.merge("tentacle1_6_root", "mantle_tip")["ok"]
    path = str(tmp_path / "two.animesh")
    assert st.save(path)["ok"]
    st.finish()
    return path


def test_inspect_lists_the_takes_where_they_play_and_the_log_one_line_per_op(two_take_project, run_cli):
    rc, out, err = run_cli("inspect", two_take_project, "--json")
    assert rc == 0, err
    info = json.loads(out)
    takes = info["takes"]
    assert [(t["name"], t["part"]) for t in takes] == [("take 1", "tentacle0_0"), ("take 2", "arm2_0")], takes
    assert takes[1]["layer"] >= takes[0]["layer"] >= 0
    assert takes[0]["start"] == pytest.approx(0.0, abs=1e-6)
    assert takes[1]["start"] == pytest.approx(0.5, abs=1e-6)   # where the shift moved it
    assert all(0.95 < t["duration"] < 1.05 for t in takes), takes
    ch, log = open_project(two_take_project)
    lines = info["edit_log_lines"]
    assert len(lines) == len(log.ops) and all("\n" not in ln and len(ln) < 200 for ln in lines)
    assert [ln.split(":")[0] for ln in lines] == [op.to_json()["op"] for op in log.ops]
    assert any(ln.startswith("merge:") and "tentacle1_6_root" in ln and "mantle_tip" in ln for ln in lines)
    rc, text, err = run_cli("inspect", two_take_project)
    assert rc == 0, err
    rows = text.splitlines()
    i = rows.index("takes: 2")
    assert rows[i + 1].split()[:2] == ["take", "1"] and "start    0.000 s" in rows[i + 1]
    assert "start    0.500 s" in rows[i + 2]
    j = next(k for k, r in enumerate(rows) if r.startswith("edit_log:"))
    assert rows[j] == f"edit_log: {len(log.ops)} ops" and len(rows[j + 1:j + 1 + len(log.ops)]) == len(log.ops)


def test_inspect_poses_of_a_project_are_what_a_session_playing_it_shows(two_take_project, run_cli, tmp_path):
    out = tmp_path / "poses.npz"
    rc, _, err = run_cli("inspect", two_take_project, "--poses", out)
    assert rc == 0, err
    z = np.load(out)
    times, wp = z["times"], z["world_positions"]
    assert times[0] == 0.0 and times[-1] == pytest.approx(0.5 + 1.0, abs=0.05)
    # a session opened on the project, played from 0, shows the same poses tick by tick
    ch, log = open_project(two_take_project)
    s = Session()
    s.open_log(log)
    s.execute("seek", {"t_timeline": 0.0})
    s.execute("play", {})
    seen = {}
    for _ in range(len(times)):
        s.step()
        seen[round(s.timeline.playhead, 6)] = pose_rows(s)[0]
    names = list(z["joint_names"])
    assert names == list(ch.skeleton.names)
    common = [k for k, t in enumerate(times) if round(float(t), 6) in seen]
    assert len(common) > 0.8 * len(times)
    for k in common:
        np.testing.assert_allclose(wp[k], seen[round(float(times[k]), 6)], atol=1e-4)
    tip = wp[:, names.index("arm2_8")]
    assert np.ptp(tip, axis=0).max() > 0.01  # take 2 moves arm 2
