"""The studio's root motion setting and symmetry button in a real window under Xvfb, driven by
real X input (xdotool): the walk bound by matching walks the squid across the floor; the
"off" radio button puts it back at rest at once and the saved project keeps the setting; the
symmetry button makes the chains symmetric to the selected bound one follow it."""
from __future__ import annotations

import numpy as np
import pytest

from animesh.scenes.project import load_project
from support.studio_window import BIG_SCREEN

pytestmark = [pytest.mark.gl, pytest.mark.slow]


def joint_world(s: dict, name: str) -> np.ndarray:
    return np.array(s["joints_world"][s["joints"].index(name)])


def chain_of(s: dict, text: str) -> list[str]:
    """The joints of a chain the session names ``first..last`` (the squid's ``arm3_0..arm3_8``)."""
    stem = text.split("..")[0].rsplit("_", 1)[0]
    return [n for n in s["joints"] if n.rsplit("_", 1)[0] == stem]


@BIG_SCREEN
def test_root_motion_off_puts_the_walking_squid_back_and_symmetry_makes_the_other_arms_follow(studio, tmp_path):
    r = studio("squid", "--stream", "walk")
    s = r.frames_pass(3)
    assert s["root_motion"] == "scale"  # on by default
    rest = joint_world(s, "mantle")
    r.key("m")
    r.wait(lambda s: s["matching"]["candidates"], 60, "candidates")
    r.key("Return")
    sel = r.wait_entry("select")
    assert sel["ok"], sel
    bound = sel["result"]["bound"][0][1]
    r.wait(lambda s: np.abs(joint_world(s, "mantle") - rest)[[0, 2]].max() > 0.05, 60, "the squid walking")
    n = len(r.entries())
    r.click_widget("rm_off")
    e = r.wait_entry("root_motion", after=n)
    assert e["ok"] and e["mode"] == "off", e
    s = r.wait(lambda s: s["root_motion"] == "off" and np.allclose(joint_world(s, "mantle"), rest, atol=1e-6),
               30, "the squid back at rest")
    # Select a joint of the bound chain (it swings on the spot now) and press Symmetry. Its
    # outer half, joint by joint: near the mantle the arms cross each other on screen, and the
    # arm moves between reading where a bone is and the click landing.
    chain = chain_of(s, bound)
    outer = chain[len(chain) // 2:][::-1][1:]
    r.key("q")
    for k in range(8):
        r.click(*r.bone_point(outer[k % len(outer)], 0.5))
        s = r.frames_pass(3)
        if s["selected_joint"] in chain:
            break
    assert s["selected_joint"] in chain, (s["selected_joint"], chain)
    n = len(r.entries())
    r.click_widget("symmetry")
    e = r.wait_entry("symmetry", after=n)
    assert e["ok"] and e["result"]["following"], e
    tips = [chain_of(s, c)[-1] for c in e["result"]["following"]]
    seen = []
    for _ in range(12):
        s = r.frames_pass(3)
        seen.append([joint_world(s, t) for t in tips])
    seen = np.array(seen)  # (samples, copies, 3)
    assert np.ptp(seen, axis=0).max(axis=1).min() > 0.01, "a symmetric copy did not move"
    e = r.save_as(str(tmp_path / "walk.animesh"))
    assert e["ok"], e
    assert load_project(str(tmp_path / "walk.animesh")).meta["session_root_motion"] == {"mode": "off"}
