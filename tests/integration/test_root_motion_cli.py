"""Root motion on the command line: stored in the project, written to GLB and BVH, off on request."""
from __future__ import annotations

import json

import numpy as np

from animesh.devices.bvh import read_bvh
from animesh.scenes.gltf_import import load_gltf
from animesh.scenes.project import open_project


def _root_travel_bvh(path) -> float:
    clip = read_bvh(path)
    r = clip.skeleton.roots()[0]
    tr = clip.local_translations[:, r]
    return float(np.linalg.norm((tr[-1] - tr[0])[[0, 2]]))


def test_retarget_stores_root_motion_and_export_writes_it(run_cli, tmp_path):
    proj = tmp_path / "walk.animesh"
    rc, out, err = run_cli("retarget", "--stream", "walk", "--target", "squid", "--out", str(proj), timeout=600)
    assert rc == 0, err
    assert "root motion scale" in out
    character, _ = open_project(str(proj))
    assert character.meta["root_motion"]["mode"] == "scale"
    for suffix in ("bvh", "glb"):
        rc, _, err = run_cli("export", str(proj), "--out", str(tmp_path / f"walk.{suffix}"), timeout=600)
        assert rc == 0, err
    travelled = _root_travel_bvh(tmp_path / "walk.bvh")
    assert travelled > 0.5
    asset = load_gltf(str(tmp_path / "walk.glb"))
    clip = next(iter(asset.clips.values()))
    r = clip.skeleton.roots()[0]
    glb = np.linalg.norm((clip.local_translations[-1, r] - clip.local_translations[0, r])[[0, 2]])
    # The same walk (the BVH's last frame is on its 30 fps grid, the GLB's last key at the end).
    assert abs(glb - travelled) < 0.02 * travelled
    rc, _, err = run_cli("export", str(proj), "--root-motion", "off", "--out", str(tmp_path / "still.bvh"), timeout=600)
    assert rc == 0, err
    assert _root_travel_bvh(tmp_path / "still.bvh") == 0.0


def test_replay_root_motion_off_and_scale_differ_only_by_a_translation(run_cli, tmp_path):
    outs = {}
    for mode in ("off", "scale"):
        npz = tmp_path / f"{mode}.npz"
        rc, text, err = run_cli("replay", "--stream", "walk", "--target", "squid", "--root-motion", mode,
                                "--out", str(npz), "--json", timeout=600)
        assert rc == 0, err
        outs[mode] = np.load(npz)
        assert json.loads(text)["ticks"] > 500
    d = outs["scale"]["world_positions"] - outs["off"]["world_positions"]
    assert np.abs(d[-1]).max() > 0.5 and np.allclose(d, d[:, :1], atol=1e-9)
    assert np.array_equal(outs["scale"]["world_rotations"], outs["off"]["world_rotations"])
    rc, _, err = run_cli("replay", "--stream", "walk", "--target", "squid", "--root-motion", "sideways", timeout=300)
    assert rc == 2 and len(err.strip().splitlines()) == 1
