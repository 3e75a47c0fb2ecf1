"""``animesh replay`` and ``animesh inspect``: determinism, the npz layout, the batch and loop
paths, tentacles that follow the arms, FK against scipy, and one-line errors."""
from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from animesh.app import cli, cmd_inspect, replay
from animesh.components.motion import Clip
from animesh.devices.bvh import read_bvh
from animesh.systems.fk import forward_kinematics

DATA = Path(__file__).resolve().parents[1] / "data"
BVH_FILES = sorted(p.name for p in DATA.glob("*.bvh"))


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# ------------------------------------------------------------------ replay: determinism and npz

def _replay_twice(run_cli, walk_path, out):
    """Two separate processes (hash seeds, thread pools and jit caches of their own), run side by
    side to halve the wall time."""
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(2) as ex:
        a = ex.submit(run_cli, "replay", "--stream", walk_path, "--target", "squid", "--json", "--out", out)
        b = ex.submit(run_cli, "replay", "--stream", walk_path, "--target", "squid", "--json")
        return a.result(), b.result()


def test_replay_is_deterministic_and_writes_the_npz_layout(run_cli, walk_path, tmp_path, walk_clip):
    out = tmp_path / "poses.npz"
    (rc1, so1, se1), (rc2, so2, se2) = _replay_twice(run_cli, walk_path, out)
    assert rc1 == 0, se1
    assert rc2 == 0, se2
    j1, j2 = json.loads(so1), json.loads(so2)
    assert j1["poses_sha256"] == j2["poses_sha256"]
    assert len(j1["poses_sha256"]) == 64
    for key in ("frames", "ticks", "seconds", "realtime_factor", "telemetry"):
        assert key in j1
    assert j1["frames"] == walk_clip.frame_count
    assert "systems" in j1["telemetry"]

    with np.load(out) as z:
        assert set(z.files) == {"times", "joint_names", "world_positions", "world_rotations"}
        times, names = z["times"], z["joint_names"]
        wp, wr = z["world_positions"], z["world_rotations"]
    t, j = len(times), len(names)
    assert times.shape == (t,) and t == j1["ticks"]
    assert names.dtype.kind == "U" and names.shape == (j,)
    assert wp.shape == (t, j, 3) and wr.shape == (t, j, 4)
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    np.testing.assert_allclose(np.diff(times), 1 / 120, rtol=1e-9)
    # The last tick shows the last frame: the file's rounded frame time (0.0083333) puts it a
    # rounding short of a whole tick, which still counts (it lies that little past the end).
    assert walk_clip.duration - 1e-9 <= times[-1] <= walk_clip.duration * (1 + 1e-4)
    np.testing.assert_allclose(np.linalg.norm(wr, axis=-1), 1.0, atol=1e-9)
    assert "tentacle0_11" in set(names.tolist()) and "mantle" in set(names.tolist())
    # The printed digest is the digest of what was written.
    assert replay.poses_digest(times, [str(n) for n in names], wp, wr) == j1["poses_sha256"]


# ------------------------------------------------------------------ batch and loop paths

def _smooth_clip(skeleton, times, seed=0):
    rng = np.random.default_rng(seed)
    f, j = len(times), skeleton.joint_count
    amp = rng.uniform(0, 0.8, (j, 3))
    phase = rng.uniform(0, 2 * np.pi, (j, 3))
    omega = rng.uniform(1, 6, (j, 3))
    rv = amp[None] * np.sin(omega[None] * times[:, None, None] + phase[None])
    rots = Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat().reshape(f, j, 4)
    return Clip(skeleton, times, rots, np.broadcast_to(skeleton.offset, (f, j, 3)), name="smooth")


def _both_paths(squid, clip):
    pairs = squid.default_binds
    b, _ = replay.replay_batch(copy.deepcopy(squid), clip, pairs)
    loop, _ = replay.replay_loop(copy.deepcopy(squid), clip, pairs)
    np.testing.assert_array_equal(b["times"], loop["times"])
    assert list(b["joint_names"]) == list(loop["joint_names"])
    return b, loop


def test_batch_and_loop_agree_exactly_on_frames_at_tick_times(small_squid, walk_clip):
    # Frame times computed exactly as the engine computes tick times (tick · dt); more frames
    # than a live track's first capacity (1024), so the loop path's buffers grow on the way.
    clip = _smooth_clip(walk_clip.skeleton, np.arange(1300) * (1.0 / 120.0))
    b, loop = _both_paths(small_squid, clip)
    assert np.abs(b["world_positions"] - loop["world_positions"]).max() <= 1e-12
    assert np.abs(b["world_rotations"] - loop["world_rotations"]).max() <= 1e-12
    # And the tentacles moved, so the agreement is not that of two rest poses.
    assert np.ptp(b["world_positions"][:, list(b["joint_names"]).index("tentacle0_11")], axis=0).max() > 0.05


def test_batch_and_loop_agree_when_frame_times_are_n_over_120(small_squid, walk_clip):
    # arange(F)/120 and arange(F)*(1/120) differ in the last bit at a few frames: both are
    # "frames at every tick"; the pose must not depend on that bit.
    clip = _smooth_clip(walk_clip.skeleton, np.arange(120) / 120.0)
    b, loop = _both_paths(small_squid, clip)
    assert np.abs(b["world_positions"] - loop["world_positions"]).max() <= 1e-9


def test_batch_and_loop_agree_on_the_real_walk(small_squid, walk_clip):
    # The walk's frame time is 0.0083333 s, a little shorter than the 1/120 s tick, so a tick
    # falls slightly after its frame: the loop holds the newest frame it has received (it cannot
    # see the next one yet), the batch interpolates towards the next frame. The gap is a tiny
    # fraction of one frame of motion.
    b, loop = _both_paths(small_squid, walk_clip)
    assert np.abs(b["world_positions"] - loop["world_positions"]).max() < 1e-3


# ------------------------------------------------------------------ tentacles follow the arms

def test_tentacles_follow_the_arms_of_the_walk(small_squid, walk_clip):
    sq = small_squid
    res, _ = replay.replay_batch(sq, walk_clip, sq.default_binds)
    names = list(res["joint_names"])
    wp = res["world_positions"]
    rest = forward_kinematics(sq.skeleton, sq.modeling)[0]
    src_wp = forward_kinematics(walk_clip.skeleton, None, walk_clip.local_rotations, walk_clip.local_translations)[0]
    src_rest = forward_kinematics(walk_clip.skeleton)[0]
    frame = np.clip(np.round(res["times"] / walk_clip.meta["frame_time"]).astype(int), 0, walk_clip.frame_count - 1)
    ssk = walk_clip.skeleton
    for tentacle, (a, b) in (("tentacle0", ("LeftArm", "LeftForeArm")), ("tentacle1", ("RightArm", "RightForeArm"))):
        idx = [names.index(f"{tentacle}_{k}") for k in range(12)]
        length = np.linalg.norm(np.diff(rest[idx], axis=0), axis=1).sum()
        tip = wp[:, idx[-1]]
        assert np.linalg.norm(tip.std(axis=0)) > 0.03 * length
        # Angle of the tentacle's first bone from rest against the source arm bone's.
        t_dir = _unit(wp[:, idx[1]] - wp[:, idx[0]])
        t_ang = np.arccos(np.clip(t_dir @ _unit(rest[idx[1]] - rest[idx[0]]), -1, 1))
        s_dir = _unit(src_wp[frame, ssk.index(b)] - src_wp[frame, ssk.index(a)])
        s_ang = np.arccos(np.clip(s_dir @ _unit(src_rest[ssk.index(b)] - src_rest[ssk.index(a)]), -1, 1))
        assert abs(np.corrcoef(t_ang, s_ang)[0, 1]) > 0.9
    # The arms the defaults leave out (5 and 6, behind) are not bound: they do not move on the
    # body (the whole squid travels with the walk's root motion).
    arm = [names.index(f"arm5_{k}") for k in range(9)] + [names.index(f"arm6_{k}") for k in range(9)]
    root = sq.skeleton.roots()[0]
    np.testing.assert_allclose(wp[:, arm] - wp[:, root:root + 1],
                               np.broadcast_to(rest[arm] - rest[root], wp[:, arm].shape), atol=1e-9)


# ------------------------------------------------------------------ inspect --poses vs scipy

def _scipy_fk(clip):
    """World positions (F, J, 3) from the raw channel values: rotations composed left to right
    in channel order (intrinsic Euler angles in degrees), position channels replacing OFFSET
    components."""
    sk = clip.skeleton
    raw, chans = clip.meta["raw"], clip.meta["channel_list"]
    f, j = raw.shape[0], sk.joint_count
    local_t = np.broadcast_to(sk.offset, (f, j, 3)).copy()
    order: dict[str, list[tuple[str, int]]] = {}
    for col, (joint, ch) in enumerate(chans):
        ji = sk.index(joint)
        if ch.endswith("position"):
            local_t[:, ji, "XYZ".index(ch[0])] = raw[:, col]
        else:
            order.setdefault(joint, []).append((ch[0], col))
    local_r = [Rotation.identity(f) for _ in range(j)]
    for joint, axes in order.items():
        seq = "".join(a for a, _ in axes)
        local_r[sk.index(joint)] = Rotation.from_euler(seq.upper(), raw[:, [c for _, c in axes]], degrees=True)
    world_r = [None] * j
    world_p = np.zeros((f, j, 3))
    for i in range(j):
        p = sk.parent[i]
        if p < 0:
            world_r[i] = local_r[i]
            world_p[:, i] = local_t[:, i]
        else:
            world_r[i] = world_r[p] * local_r[i]
            world_p[:, i] = world_p[:, p] + world_r[p].apply(local_t[:, i])
    return world_p, np.stack([r.as_quat() for r in world_r], axis=1)


@pytest.mark.parametrize("name", BVH_FILES)
def test_inspect_poses_agree_with_scipy_forward_kinematics(name, tmp_path, capsys):
    out = tmp_path / "poses.npz"
    rc = cmd_inspect.run(argparse.Namespace(file=str(DATA / name), json=False, poses=str(out)))
    assert rc == 0
    assert "frames" in capsys.readouterr().out
    clip = read_bvh(DATA / name)
    want_p, want_r = _scipy_fk(clip)
    with np.load(out) as z:
        assert z["world_positions"].shape == want_p.shape
        assert list(z["joint_names"]) == clip.skeleton.names
        np.testing.assert_allclose(z["times"], clip.times - clip.times[0])
        err = np.abs(z["world_positions"] - want_p).max()
        assert err <= 1e-4 * clip.skeleton.size(), err
        got_r = z["world_rotations"]
    d = np.minimum(np.abs(got_r - want_r).max(-1), np.abs(got_r + want_r).max(-1))
    assert d.max() < 1e-6


def test_inspect_cli_writes_poses_and_json(run_cli, walk_path, tmp_path, walk_clip):
    out = tmp_path / "walk.npz"
    rc, so, se = run_cli("inspect", walk_path, "--json", "--poses", out)
    assert rc == 0, se
    info = json.loads(so)
    assert info["frames"] == 524
    assert abs(info["frame_time"] - 0.0083333) < 1e-12
    assert "LeftArm" in info["joints"]
    assert info["channel_orders"]["Hips"] == "ZYX"
    want_p, _ = _scipy_fk(walk_clip)
    with np.load(out) as z:
        assert np.abs(z["world_positions"] - want_p).max() <= 1e-4 * walk_clip.skeleton.size()


# ------------------------------------------------------------------ one-line errors

def _bad_files(tmp_path, walk_path):
    text = walk_path.read_text()
    motion = text.index("MOTION")
    first_frame = text.index("\n", text.index("Frame Time")) + 1
    files = {
        "truncated_hierarchy.bvh": text[: motion // 2],
        "truncated_frame.bvh": text[: first_frame + 40],
        "truncated_mid_data.bvh": text[: len(text) // 2].rsplit(" ", 3)[0],
        "bad_number.bvh": text[:first_frame] + "1.0 abc" + text[first_frame + 7:],
        "bad_channel.bvh": text.replace("Zrotation", "Qrotation", 1),
        "empty.bvh": "",
        "binary.bvh": "\x00\x01\x02garbage\xff" * 10,
        "no_motion.bvh": text[:motion],
    }
    paths = {}
    for n, body in files.items():
        p = tmp_path / n
        p.write_text(body, encoding="latin-1" if n == "binary.bvh" else "utf-8")
        paths[n] = p
    return paths


def _main(argv, capsys):
    rc = cli.main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _one_line_error(rc, err):
    assert rc == 2, err
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1 and lines[0].strip(), err
    assert "Traceback" not in err


@pytest.mark.parametrize("bad", ["truncated_hierarchy.bvh", "truncated_frame.bvh", "truncated_mid_data.bvh",
                                 "bad_number.bvh", "bad_channel.bvh", "empty.bvh", "binary.bvh", "no_motion.bvh"])
def test_malformed_bvh_gives_one_line_and_status_2(bad, tmp_path, walk_path, capsys):
    path = _bad_files(tmp_path, walk_path)[bad]
    rc, out, err = _main(["inspect", path], capsys)
    _one_line_error(rc, err)
    assert bad in err  # names the file
    rc, out, err = _main(["replay", "--stream", path, "--target", walk_path,
                          "--bind", "LeftArm,LeftForeArm=LeftArm,LeftForeArm"], capsys)
    _one_line_error(rc, err)


def test_truncated_bvh_through_the_real_cli_process(run_cli, tmp_path, walk_path):
    path = _bad_files(tmp_path, walk_path)["truncated_mid_data.bvh"]
    rc, out, err = run_cli("replay", "--stream", path, "--target", "squid", "--json")
    _one_line_error(rc, err)
    assert "line" in err and out == ""


@pytest.mark.parametrize("args,needle", [
    (["--stream", "missing.bvh"], "no such file"),
    (["--bind", "LeftArm,LeftForeArm,NoSuchJoint=LeftArm,LeftForeArm"], "NoSuchJoint"),
    (["--bind", "LeftArm,LeftHand=LeftArm,LeftForeArm"], "not a bone"),
    (["--bind", "LeftArm,LeftForeArm=LeftArm,Nope"], "Nope"),
    (["--bind", "LeftArm,LeftForeArm"], "="),
    (["--bind", "LeftArm=LeftArm"], "two joints"),
    (["--dt", "0"], "--dt"),
    (["--dt", "-0.01"], "--dt"),
    (["--dt", "nan"], "--dt"),
    (["--stream", "folder"], "folder"),
    (["--stream", "notes.txt"], "unknown stream format"),
    (["--target", "nosuchscene"], "no such file"),
    (["--out", "no/such/dir/p.npz"], "does not exist"),
])
def test_bad_replay_arguments_give_one_line_and_status_2(args, needle, walk_path, capsys, tmp_path):
    argv = {"--stream": str(walk_path), "--target": str(walk_path),
            "--bind": "LeftArm,LeftForeArm,LeftHand=LeftArm,LeftForeArm,LeftHand"}
    extra = []
    for k, v in zip(args[::2], args[1::2]):
        if k in argv:
            argv[k] = v
            if v in ("missing.bvh", "folder", "notes.txt"):
                argv[k] = str(tmp_path / v)
                if v == "folder":
                    (tmp_path / v).mkdir()
                if v == "notes.txt":
                    (tmp_path / v).write_text("hello")
        else:
            extra += [k, str(tmp_path / v) if k == "--out" else v]
    rc, out, err = _main(["replay", *[x for kv in argv.items() for x in kv], *extra], capsys)
    _one_line_error(rc, err)
    assert needle in err


def test_bad_bind_through_the_real_cli_process(run_cli, walk_path):
    rc, out, err = run_cli("replay", "--stream", walk_path, "--target", "squid", "--bind", "LeftArm,LeftForeArm")
    _one_line_error(rc, err)
    assert "--bind" in err
    rc, out, err = run_cli("replay", "--stream", walk_path, "--target", walk_path, "--dt", "abc")
    _one_line_error(rc, err)


def test_unknown_command_is_one_clean_line(capsys):
    assert cli.main(["nosuchcommand"]) == 2
    err = capsys.readouterr().err
    _one_line_error(2, err)
    assert err.startswith("animesh: ") and "nosuchcommand" in err
