"""Root motion in a session: a source given root_motion moves the bound character as replay
does (the same scaled travel), rotations untouched; the setting is stored in the project."""
from __future__ import annotations

import numpy as np

from animesh.app.replay import replay_batch
from animesh.scenes.loaders import load_stream, load_target
from support.paths import WALK

ARM = [f"arm0_{i}" for i in range(9)]
LEG = ["LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase"]


def _session_walk(root_motion):
    from animesh.app.session.core import Session, pose_rows
    from animesh.app.session.runner import run_commands
    from animesh.app.session.script import parse_script
    from animesh.systems.editing.log import EditLog
    seen = []
    s = Session()
    s.open_log(EditLog(load_target("squid")))
    source = {"t": 0.0, "do": "source", "stream": "walk"}
    if root_motion:
        source["root_motion"] = root_motion
    script = [source, {"t": 0.0, "do": "bind", "pairs": [",".join(LEG) + "=" + ",".join(ARM)]},
              {"t": 2.0, "do": "end"}]
    run_commands(s, parse_script(script), on_tick=lambda s: seen.append(pose_rows(s)))
    assert all(e["ok"] for e in s.entries), s.entries
    return s, np.array([p for p, _ in seen]), np.array([r for _, r in seen])


def test_a_session_source_with_root_motion_moves_the_squid_as_replay_does(tmp_path):
    from animesh.scenes.project import load_project
    s, wp, wr = _session_walk("scale")
    assert s.execute("save", {"path": str(tmp_path / "s.animesh")})["ok"]
    assert load_project(str(tmp_path / "s.animesh")).meta["session_root_motion"]["mode"] == "scale"
    bad = s.execute("source", {"stream": "walk", "root_motion": "sideways"})
    assert not bad["ok"] and "use off, scale or copy" in bad["error"]
    off, wp0, wr0 = _session_walk("off")
    assert s.character.meta["session_root_motion"]["mode"] == "scale"
    assert off.character.meta["session_root_motion"] == {"mode": "off"}
    # The session's default for a live link's chains is scale, as replay's.
    default, wp1, _ = _session_walk(None)
    assert default.character.meta["session_root_motion"]["mode"] == "scale"
    np.testing.assert_allclose(wp1, wp, atol=1e-12)
    travel = wp[:, 0] - wp0[:, 0]
    # The walk heads along +z: the squid crosses the floor; rotations are untouched and every
    # joint moves with the root.
    assert np.abs(travel[:, [0, 2]]).max() > 0.5
    assert np.allclose(wp - wp0, travel[:, None, :], atol=1e-9)
    assert np.allclose(wr, wr0, atol=1e-12)
    # The same scaled travel as replay's at the session's source times.
    clip = load_stream(str(WALK))
    squid = load_target("squid")
    squid.tracks = list(squid.tracks)
    res, _ = replay_batch(squid, clip, [(LEG, ARM)], root_motion="scale")
    shift = res["world_positions"][:, 0] - replay_batch(load_target("squid"), clip, [(LEG, ARM)],
                                                         root_motion="off")[0]["world_positions"][:, 0]
    n = min(len(shift), len(travel)) - 1
    assert np.abs(travel[1:n] - shift[1:n]).max() < 0.01 * np.abs(shift[:n]).max() + 1e-3
