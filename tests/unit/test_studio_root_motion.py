"""The studio's root motion setting and symmetry button without the window: the setting moves
the live character at once, goes into the saved project and comes back with it; the symmetry
action makes the other arms follow the bound one."""
from __future__ import annotations

import numpy as np

from animesh.app.session.core import pose_rows
from animesh.app.studio.controller import Studio
from animesh.scenes.project import load_project

LEG = "LeftUpLeg,LeftLeg,LeftFoot,LeftToeBase"
ARM = ",".join(f"arm0_{i}" for i in range(9))


def frames(st: Studio, seconds: float, t: float, fps: float = 30.0) -> float:
    for _ in range(int(round(seconds * fps))):
        t += 1.0 / fps
        st.advance(t)
    return t


def test_root_motion_setting_moves_the_live_squid_and_is_kept_in_the_project(tmp_path):
    st = Studio(str(tmp_path / "o"), autosave=False)
    assert st.open("squid")["ok"]
    mantle = st.character.skeleton.names.index("mantle")
    st.advance(0.0)
    rest = pose_rows(st.session)[0][mantle].copy()
    assert st.connect_stream("walk")["ok"]
    st.bind_pairs = [f"{LEG}={ARM}"]
    assert st.bind_now()["ok"]
    t = frames(st, 2.0, 0.0)
    walked = pose_rows(st.session)[0][mantle]
    assert np.abs(walked - rest)[[0, 2]].max() > 0.3  # scale by default: the squid walks
    assert st.set_root_motion("off")["ok"]
    t = frames(st, 0.2, t)
    assert np.array_equal(pose_rows(st.session)[0][mantle], rest)  # off at once: back at rest
    path = str(tmp_path / "p.animesh")
    assert st.save(path)["ok"]
    assert load_project(path).meta["session_root_motion"] == {"mode": "off"}
    again = Studio(str(tmp_path / "o2"), autosave=False)
    assert again.open(path)["ok"] and again.root_motion == "off"
    # The symmetry action: the other arms follow the bound one.
    st.selected_joint = "arm0_3"
    e = st.follow_symmetric(st.selected_joint)
    assert e["ok"] and len(e["result"]["following"]) == 7, e
    assert st.follow_symmetric(None) is None and not st.message_ok


def test_a_project_made_by_retarget_walks_in_the_studio_as_its_replay_does(tmp_path):
    # retarget stores the clip's travel with the project; played in the studio, the squid must
    # travel where pose/replay put it at each playhead time, not walk on the spot.
    from animesh.app.cli import main
    from animesh.systems.retarget.root_motion import travel_at

    path = str(tmp_path / "walk.animesh")
    assert main(["retarget", "--stream", "walk", "--target", "squid", "--bind", f"{LEG}={ARM}", "--out", path]) == 0
    project = load_project(path)
    assert project.meta["root_motion"]["mode"] == "scale"
    st = Studio(str(tmp_path / "o"), autosave=False)
    assert st.open(path)["ok"]
    mantle = st.character.skeleton.names.index("mantle")
    st.advance(0.0)
    start = pose_rows(st.session)[0][mantle].copy()
    assert st.command("play")["ok"]
    frames(st, 2.0, 0.0)
    playhead = st.timeline.playhead
    expected = travel_at(project, [playhead])[0] - travel_at(project, [0.0])[0]
    assert np.linalg.norm(expected[[0, 2]]) > 0.3  # the walk carries the squid away
    moved = pose_rows(st.session)[0][mantle] - start
    assert np.allclose(moved, expected, atol=1e-5)
