"""Root motion at the kiosk, on simulated children (headless): a child who walks walks the
creature they drive, and it stays inside the stage box ([stage] half_width of its own heights
either way of where it rests); with [stage] root_motion off it stays put."""
from __future__ import annotations

import numpy as np
import pytest

from animesh.app.kiosk.stage import creature_height
from animesh.app.kiosk.visitors import Move
from animesh.app.session.core import pose_rows
from support.kiosk_runs import child, events, kiosk_config, run_plan

pytestmark = pytest.mark.slow


def _walk(state_dir, **stage):
    """A child who takes a part, then steps 1.2 m sideways and 1 m back, playing on. Returns the
    creature's height and its root's world position every frame (rest first)."""
    cfg = kiosk_config(state_dir, stage=stage)
    v = child(1, 6.0, "wide", play=1.5, x=-0.6,
              extra=(Move("step", 1.2, dx=1.2), Move("play", 1.5, pose="wide"), Move("step", 1.0, dz=1.0),
                     Move("play", 1.5, pose="wide")))
    seen = []

    def watch(k):
        s = k.stages[0].session
        root = int(s.character.skeleton.roots()[0])
        seen.append(pose_rows(s)[0][root].copy())
    k = run_plan(cfg, [v], seconds=16.0, on_frame=watch)
    height = creature_height(k.stages[0].session.character)
    k.close()
    assert events(state_dir, "select"), "the child never took a part"
    return height, np.array(seen)


def test_a_walking_child_walks_the_creature_and_it_stays_inside_the_stage_box(tmp_path):
    height, root = _walk(tmp_path / "on", half_width=0.2)
    travel = root - root[0]
    box = 0.2 * height
    assert np.abs(travel[:, [0, 2]]).max() <= box + 1e-9          # never past the edge
    assert np.abs(travel[:, [0, 2]]).max(axis=0).min() > 0.9 * box  # to the edge sideways and back
    # Off: the creature does not travel at all.
    _, still = _walk(tmp_path / "off", root_motion="off")
    assert np.array_equal(still, np.broadcast_to(still[0], still.shape))
