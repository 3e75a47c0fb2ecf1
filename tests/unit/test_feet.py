"""Feet that stay planted: with --feet the target's ankles hold still while the source's feet
are in contact (the built-in CMU walk onto a BVH humanoid of other proportions)."""
from __future__ import annotations

import numpy as np

from animesh.app.replay import replay_batch, resolve_pairs
from animesh.components import quat
from animesh.scenes.loaders import load_stream, load_target
from animesh.systems.fk import forward_kinematics
from animesh.systems.retarget.feet import LEGS, contact_slide, foot_contacts
from support.paths import DATA, WALK


def _walk(feet):
    clip = load_stream(str(WALK))
    tgt = load_target(str(DATA / "dme_rest.bvh"))
    tgt.tracks = list(tgt.tracks)
    res, _ = replay_batch(tgt, clip, resolve_pairs(tgt, clip, []), feet=feet)
    return clip, tgt, res


def _per_metre(skeleton) -> float:
    """Units per metre of a body taken as 1.7 m tall (the file's units are its own)."""
    return float(np.ptp(forward_kinematics(skeleton)[0][:, 1])) / 1.7


def test_feet_hold_still_during_the_sources_contacts():
    clip, tgt, planted = _walk(True)
    _, _, free = _walk(False)
    t = planted["times"]
    unit = _per_metre(tgt.skeleton)
    for leg in LEGS:  # both feet touch down for a good share of the walk
        assert 0.1 < foot_contacts(clip, leg, t).mean() < 0.6
    before = contact_slide(clip, tgt.skeleton, t, free["world_positions"]) / unit
    after = contact_slide(clip, tgt.skeleton, t, planted["world_positions"]) / unit
    assert before > 0.03  # the retargeted walk skates by centimetres
    assert after < 0.01   # planted: under 1 cm
    assert any("feet: LeftFoot, RightFoot held" in n for n in tgt.meta["_notes"])
    # Outside contacts, and above the legs, nothing changed; bone lengths are kept.
    hips = tgt.skeleton.index("Hips")
    assert np.allclose(planted["world_positions"][:, hips], free["world_positions"][:, hips])
    for leg in LEGS:
        idx = [tgt.skeleton.index(n) for n in leg]
        for a, b in zip(idx[:-1], idx[1:]):
            la = np.linalg.norm(planted["world_positions"][:, b] - planted["world_positions"][:, a], axis=1)
            lb = np.linalg.norm(free["world_positions"][:, b] - free["world_positions"][:, a], axis=1)
            assert np.allclose(la, lb, atol=1e-9)
    # Rotations stay unit and agree with the positions (a child sits at its parent's rotated offset).
    wp, wr = planted["world_positions"], planted["world_rotations"]
    assert np.allclose(np.linalg.norm(wr, axis=-1), 1.0, atol=1e-9)
    sk = tgt.skeleton
    knee, ankle = sk.index("LeftLeg"), sk.index("LeftFoot")
    off = sk.offset[ankle]
    assert np.allclose(wp[:, knee] + quat.rotate(wr[:, knee], np.broadcast_to(off, wp[:, knee].shape)),
                       wp[:, ankle], atol=1e-6)


def test_export_with_feet_writes_the_planted_walk_that_a_bvh_reader_plays(tmp_path):
    # export --stream --feet: the BVH written, read back and played by its own channels, keeps
    # each ankle still during the source's contacts, where the export without it slides.
    from animesh.app.cli import main
    from animesh.devices.bvh import read_bvh

    target = str(DATA / "dme_rest.bvh")
    slides = {}
    for feet in (False, True):
        out = tmp_path / f"walk_{feet}.bvh"
        assert main(["export", target, "--stream", str(WALK), "--out", str(out)] + (["--feet"] if feet else [])) == 0
        back = read_bvh(str(out))
        wp = forward_kinematics(back.skeleton, None, back.local_rotations, back.local_translations)[0]
        slides[feet] = contact_slide(load_stream(str(WALK)), back.skeleton, back.times - back.times[0], wp)
    unit = _per_metre(load_target(target).skeleton)
    assert slides[False] / unit > 0.03 and slides[True] / unit < 0.01, slides
    assert main(["export", target, "--feet", "--out", str(tmp_path / "x.bvh")]) == 2  # no stream: one line
