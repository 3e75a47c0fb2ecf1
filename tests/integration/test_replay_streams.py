"""Replaying device recordings onto the squid: a real Leap recording and an OSC Kinect take,
with no --bind (the stream's own arm chains drive the scene's default targets)."""
import json

import numpy as np

from animesh.app import cli
from animesh.devices.leap import leap_playback_clip, load_playback


def test_leap_playback_clip_holds_the_recordings_positions(data_dir):
    path = data_dir / "leap" / "leapjs-playback_wave.json"
    clip = leap_playback_clip(str(path))
    raw = load_playback(str(path))
    assert clip.frame_count == len(raw) and clip.times[0] == 0.0 and np.all(np.diff(clip.times) > 0)
    # the recording's own microsecond clock, in seconds
    assert abs(clip.duration - (raw[-1]["timestamp"] - raw[0]["timestamp"]) * 1e-6) < 1e-9
    names = clip.skeleton.names
    hand = next(h for h in raw[0]["hands"])
    side = "left" if hand["type"] == "left" else "right"
    mine = [i for i, n in enumerate(names) if n.startswith(side + "_")]
    assert np.all(np.isfinite(clip.world_positions[:, mine]))
    # The hand the recording never shows is absent: NaN, not a hand at the rest pose.
    assert np.all(np.isnan(np.delete(clip.world_positions, mine, axis=1)))
    palm = clip.world_positions[0, names.index(f"{side}_palm")]
    # positions stay in the recording's millimetres (the topology's units say so)
    np.testing.assert_allclose(palm, hand["palmPosition"], rtol=0, atol=1e-9)
    assert clip.meta["units"] == 0.001


def test_replay_of_a_leap_recording_without_bind_moves_a_tentacle(data_dir, tmp_path, capsys):
    out = tmp_path / "p.npz"
    rc = cli.main(["replay", "--stream", str(data_dir / "leap" / "leapjs-playback_wave.json"),
                   "--target", "squid", "--out", str(out), "--json"])
    assert rc == 0
    info = json.loads(capsys.readouterr().out)
    assert any("arm-like chains" in w for w in info["warnings"])
    z = np.load(out)
    names = list(z["joint_names"])
    tips = [names.index("tentacle0_11"), names.index("tentacle1_11")]
    swing = np.ptp(z["world_positions"][:, tips], axis=0).max()
    assert swing > 0.05  # metres: the waving hand swings a tentacle tip
