"""replay, retarget and batch take match's view options; --match past the candidates says how many."""
from __future__ import annotations

import json

import pytest

from animesh.scenes.project import open_project
from support.paths import data_file

FREE = str(data_file("bvhpython_test_freebvh.bvh"))
LEGS = ("mixamorig:Hips,mixamorig:LeftUpLeg,mixamorig:LeftLeg,mixamorig:LeftFoot,"
        "mixamorig:RightUpLeg,mixamorig:RightLeg,mixamorig:RightFoot")


def _bindings(run_cli, *extra):
    rc, out, err = run_cli("replay", "--stream", FREE, "--target", "squid", "--match", "0", "--json", *extra,
                           timeout=600)
    assert rc == 0, err
    return json.loads(out)["bindings"]


@pytest.mark.slow
def test_replay_source_joints_choose_what_is_matched(run_cli):
    legs = _bindings(run_cli, "--source-joints", LEGS)
    assert legs and all(set(b["source"]) <= set(LEGS.split(",")) for b in legs)
    assert legs != _bindings(run_cli)


def test_replay_match_past_the_candidates_is_one_line_in_good_grammar(run_cli):
    rc, out, err = run_cli("replay", "--stream", str(data_file("bvhio_example.bvh")), "--target",
                           str(data_file("pybvh_standard_skeleton.bvh")), "--match", "2", timeout=600)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "there are only 2 candidates (--match 0…1)" in err


def test_retarget_stores_the_view_options_and_refuses_an_unknown_joint(run_cli, tmp_path):
    out = tmp_path / "p.animesh"
    rc, _, err = run_cli("retarget", "--stream", FREE, "--target", "squid", "--match", "0", "--view", "side",
                         "--source-joints", LEGS, "--out", str(out), timeout=600)
    assert rc == 0, err
    character, _ = open_project(str(out))
    settings = character.meta["retarget"]
    assert settings["view"] == "side" and settings["source_joints"] == LEGS
    assert all(set(s) <= set(LEGS.split(",")) for s, _ in settings["bindings"])
    rc, _, err = run_cli("retarget", "--stream", FREE, "--target", "squid", "--match", "0",
                         "--source-joints", "NoSuchJoint", "--out", str(out), timeout=600)
    assert rc == 2 and "NoSuchJoint" in err and len(err.strip().splitlines()) == 1
