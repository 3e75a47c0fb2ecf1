"""Replaying a session writes only under its --out folder (app.session.script.under_folder),
and a session log reads as the script of its commands."""
from __future__ import annotations

import json

from animesh.app.session.script import Command, read_script, under_folder


def test_saves_and_exports_go_under_the_folder_with_their_names_and_clashes_numbered(tmp_path):
    cmds = [Command(0.0, "save", {"path": "/home/me/work/squid.animesh"}),
            Command(0.5, "export", {"path": "/home/me/work/squid.glb"}),
            Command(1.0, "save", {"path": "/elsewhere/squid.animesh"}),
            Command(1.5, "save", {"path": "/home/me/work/squid.animesh"}),
            Command(2.0, "save", {"path": "rel/session.animesh"}),
            Command(2.5, "seek", {"t_timeline": 0.0})]
    out, moved = under_folder(cmds, str(tmp_path))
    paths = [c.args.get("path") for c in out]
    assert paths[:5] == [str(tmp_path / "squid.animesh"), str(tmp_path / "squid.glb"),
                         str(tmp_path / "squid-2.animesh"), str(tmp_path / "squid.animesh"),
                         str(tmp_path / "session-2.animesh")]  # the replay writes session.animesh itself
    assert out[5].args == {"t_timeline": 0.0} and cmds[0].args["path"] == "/home/me/work/squid.animesh"
    assert moved["/elsewhere/squid.animesh"] == str(tmp_path / "squid-2.animesh")


def test_a_session_log_reads_as_its_commands(tmp_path):
    log = {"studio": True, "dt": 1 / 120, "entries": [
        {"tick": 0, "t": 0.0, "do": "load", "target": "squid", "ok": True, "result": {"joints": 102}},
        {"tick": 12, "t": 0.1, "do": "seek", "t_timeline": 0.5, "ok": False, "error": "whatever"},
        {"tick": 30, "t": 0.25, "do": "edit", "op": "cut", "bone": "arm1_4", "at": 0.5, "ok": True, "result": {}}]}
    p = tmp_path / "session-log.json"
    p.write_text(json.dumps(log))
    cmds = read_script(p)
    assert [(c.t, c.do, c.args) for c in cmds] == [(0.0, "load", {"target": "squid"}),
                                                  (0.1, "seek", {"t_timeline": 0.5}),
                                                  (0.25, "edit", {"op": "cut", "bone": "arm1_4", "at": 0.5})]
