"""The golden cases: small fixed inputs (a BVH, glTF animations, a recording) replayed headless
as ``animesh replay`` does, with what a golden file keeps of each: in ``tests/golden/golden.json``
the ticks, joint names, body size and ``poses_sha256`` (information: it holds on the machine and
package versions that wrote it), in ``tests/golden/golden_poses.npz`` every tick's joint positions
and rotations (``animesh.scenes.golden``). ``tests/golden/make_golden.py`` writes both once (and
whenever a change in numerics is approved); ``tests/golden/test_golden.py`` compares a run with
them within the tolerance of ``animesh.scenes.golden``."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from animesh.app.replay import poses_digest, replay_batch, resolve_pairs
from animesh.components.capture import Frame
from animesh.devices.leap import LeapPlaybackSource, leap_topology
from animesh.devices.recording import RecordingWriter
from animesh.scenes.golden import body_size
from animesh.scenes.loaders import load_stream, load_target, parse_bind
from animesh.systems.matching.ranking import match_pairs_for_replay

TESTS = Path(__file__).resolve().parents[1]
GOLDEN = TESTS / "golden" / "golden.json"
GOLDEN_POSES = TESTS / "golden" / "golden_poses.npz"
RECORDING = TESTS / "golden" / "leap_wave.mcap"
TENTACLE0 = ",".join(f"tentacle0_{i}" for i in range(12))
TENTACLE1 = ",".join(f"tentacle1_{i}" for i in range(12))
# name → (stream, target, --bind list or {"match": K, "flip_y": bool})
CASES = {
    "bvh_walk_squid": ("walk", "squid", []),
    "bvh_walk_squid_match0_flip": ("walk", "squid", {"match": 0, "flip_y": True}),
    "gltf_fox_walk_squid": ("tests/data/gltf/Fox.glb#Walk", "squid",
                            [f"b_LeftUpperArm_09,b_LeftForeArm_010,b_LeftHand_011={TENTACLE0}",
                             f"b_RightUpperArm_06,b_RightForeArm_07,b_RightHand_08={TENTACLE1}"]),
    "gltf_mixamo_joint_by_joint": ("tests/data/animation/mixamo_freebvh_animation.glb#mixamo.com",
                                   "tests/data/bvhpython_test_freebvh.bvh", []),
    "recording_leap_wave_squid": ("tests/golden/leap_wave.mcap", "squid", []),
}


def make_recording(path: Path = RECORDING) -> None:
    """The golden recording: the real leapjs-playback wave (one right hand) through our
    recording writer, frame for frame."""
    src = LeapPlaybackSource(str(TESTS / "data" / "leap" / "leapjs-playback_wave.json"))
    with RecordingWriter(path) as w:
        w.add_stream("leap", leap_topology())
        for f in src.frames():
            w.write_frame("leap", Frame(f.t_device, f.t_engine, f.positions, confidence=f.confidence))


def run_case(name: str) -> dict:
    """One case replayed now (paths relative to the repository): its golden.json entry and, under
    "positions" (T, J, 3) and "rotations" (T, J, 4) float64, every tick's poses."""
    stream, target, binds = CASES[name]
    root = TESTS.parent
    spec = stream if stream == "walk" else str(root / stream)
    clip = load_stream(spec)
    character = load_target(target if target == "squid" else str(root / target))
    flip = False
    if isinstance(binds, dict):
        pairs = match_pairs_for_replay(clip, character, binds["match"])
        flip = bool(binds.get("flip_y"))
    else:
        pairs = resolve_pairs(character, clip, [parse_bind(b) for b in binds])
    res, _ = replay_batch(character, clip, pairs, flip_y=flip)
    names = [str(n) for n in res["joint_names"]]
    pos, rot = np.asarray(res["world_positions"]), np.asarray(res["world_rotations"])
    return {"stream": stream, "target": target, "binds": binds, "ticks": len(res["times"]), "joint_names": names,
            "body_size": body_size(pos),
            "poses_sha256": poses_digest(res["times"], names, res["world_positions"], res["world_rotations"]),
            "positions": pos, "rotations": rot}
