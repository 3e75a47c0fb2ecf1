"""Symmetric parts: the chains that repeat a bound one around the vertical axis follow its
motion expressed in their own frame, with a phase offset per copy; other chains are not taken."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from animesh.app.replay import follow_symmetric, replay_batch
from animesh.components import quat
from animesh.components.character import Character
from animesh.components.motion import Clip
from animesh.components.skeleton import Skeleton
from animesh.scenes.loaders import load_stream, load_target
from animesh.systems.fk import forward_kinematics
from animesh.systems.retarget import chains as retarget
from animesh.systems.retarget.symmetry import reflection_across, rotation_about, symmetric_copies
from support.paths import WALK

UP = np.array([0.0, 1.0, 0.0])
ARM = [f"arm0_{i}" for i in range(9)]
LEG = ["LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase"]


def _star(shape, maps):
    """A root at the origin and one arm per map (3, 3): arm i's rest joints are maps[i] @ shape
    (M, 3), so every arm is an exact image of arm 0."""
    names, parent, offset = ["root"], [-1], [np.zeros(3)]
    for i, m in enumerate(maps):
        pts = shape @ np.asarray(m).T
        for j, p in enumerate(pts):
            names.append(f"a{i}_{j}")
            parent.append(0 if j == 0 else len(names) - 2)
            offset.append(p if j == 0 else p - pts[j - 1])
    return Character("star", Skeleton(names, np.array(parent), np.array(offset)))


def _source(rng, frames=6):
    """A 4-joint source chain turning at random."""
    sk = Skeleton(["s0", "s1", "s2", "s3"], np.array([-1, 0, 1, 2]),
                  np.array([[0, 0, 0], [0.3, 0, 0], [0.3, 0.05, 0], [0.25, 0, 0.05]]))
    axes = rng.normal(size=(frames, 4, 3))
    angles = rng.uniform(-1.2, 1.2, size=(frames, 4))
    rots = quat.from_axis_angle(axes / np.linalg.norm(axes, axis=2, keepdims=True), angles)
    trans = np.broadcast_to(sk.offset, (frames, 4, 3)).copy()
    return Clip(sk, np.linspace(0.0, 1.0, frames), rots, trans, name="wave")


def _bone_dirs(character, names, t):
    wp = retarget.pose_at(character, t)[0]
    idx = character.skeleton.chain(names)
    d = np.diff(wp[:, idx] if np.ndim(t) else wp[idx], axis=-2)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _shape(rng, joints):
    """A random arm leaving the axis at radius ~0.3 on +X."""
    start = np.array([0.3, 0.1 * rng.standard_normal(), 0.0])
    steps = rng.normal(size=(joints - 1, 3)) * 0.1 + np.array([0.12, -0.05, 0.0])
    return np.concatenate([[start], start + np.cumsum(steps, axis=0)])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 6), joints=st.integers(3, 6), mirror=st.booleans())
def test_each_symmetric_copy_moves_as_the_bound_chain_in_its_own_frame(seed, n, joints, mirror):
    rng = np.random.default_rng(seed)
    shape = _shape(rng, joints)
    if mirror:
        # Arm 0 and its mirror image across a vertical plane through the axis.
        plane = rotation_about(UP, rng.uniform(0.3, 2.8)) @ np.array([0.0, 0.0, 1.0])
        maps = [np.eye(3), reflection_across(plane)]
    else:
        angles = np.sort(rng.uniform(0.2, 2 * np.pi - 0.2, size=n - 1))
        angles = angles[np.concatenate([[True], np.diff(angles) > 0.2])]
        maps = [np.eye(3)] + [rotation_about(UP, a) for a in angles]
    ch = _star(shape, maps)
    clip = _source(rng)
    bound = retarget.bind_clip_chains(ch, clip, [(["s0", "s1", "s2", "s3"], [f"a0_{j}" for j in range(joints)])])
    kind = "mirror" if mirror else "rotation"
    copies = symmetric_copies(ch, bound[0].target_joints, kind=kind)
    assert sorted(c.joints[0] for c in copies) == sorted(f"a{i}_0" for i in range(1, len(maps)))
    follow_symmetric(ch, bound, kind)
    times = rng.uniform(0.0, 1.0, size=5)
    d0 = _bone_dirs(ch, bound[0].target_joints, times)
    for c in copies:
        i = int(c.joints[0][1:].split("_")[0])
        assert np.allclose(c.map, maps[i], atol=1e-9)
        dk = _bone_dirs(ch, list(c.joints), times)
        assert np.allclose(dk, d0 @ maps[i].T, atol=1e-6)


def test_auto_tells_a_mirror_from_a_rotation_by_the_chains_handedness():
    # An arm that curls sideways: its mirror image is no rotated copy of it.
    shape = np.array([[0.3, 0, 0], [0.45, -0.05, 0.1], [0.6, -0.1, 0.25], [0.7, -0.2, 0.35]])
    m = reflection_across([1.0, 0.0, 0.0])  # the YZ plane: arm 1 on -X
    r = rotation_about(UP, np.pi)
    ch = _star(shape, [np.eye(3), m, rotation_about(UP, np.pi / 2)])
    found = {c.joints[0]: c for c in symmetric_copies(ch, [f"a0_{j}" for j in range(4)])}
    assert found["a1_0"].relation == "mirror" and np.allclose(found["a1_0"].map, m)
    assert found["a2_0"].relation == "rotation"
    assert not np.allclose(r @ shape[2], m @ shape[2])  # the two relations differ on this arm


def _squid_walk(symmetry=None, phase=0.0):
    clip = load_stream(str(WALK))
    squid = load_target("squid")
    squid.tracks = list(squid.tracks)
    res, _ = replay_batch(squid, clip, [(LEG, ARM)], symmetry=symmetry, symmetry_phase=phase)
    return squid, res


def _arm(squid, a):
    return squid.skeleton.chain([f"arm{a}_{i}" for i in range(9)])


def test_one_bound_squid_arm_moves_all_eight():
    squid, res = _squid_walk("auto")
    wp, wr = res["world_positions"], res["world_rotations"]
    copies = {c.joints[0]: c for c in symmetric_copies(squid, ARM)}
    assert sorted(copies) == [f"arm{a}_0" for a in range(1, 8)]
    i0 = _arm(squid, 0)
    tip0 = wp[:, i0[-1]] - wp[:, 0]  # relative to the mantle: root motion moves the squid as a whole
    # Each bone's world turn away from its pose at t = 0.
    turn0 = quat.multiply(wr[:, i0[:-1]], quat.conjugate(wr[:1, i0[:-1]]))
    for a in range(1, 8):
        c = copies[f"arm{a}_0"]
        ik = _arm(squid, a)
        tip = wp[:, ik[-1]] - wp[:, 0]
        assert np.linalg.norm(tip - tip[0], axis=1).max() > 0.05  # every arm's tip moves (cm-scale walk swing)
        # Its bones turn as arm 0's, rotated into its place: R W R^-1.
        turn = quat.multiply(wr[:, ik[:-1]], quat.conjugate(wr[:1, ik[:-1]]))
        r = quat.from_matrix(c.basis_rotation)
        expect = quat.multiply(r[None, None], quat.multiply(turn0, quat.conjugate(r)[None, None]))
        assert np.abs(np.abs(np.sum(turn * expect, axis=-1)) - 1.0).max() < 1e-9
        # Arm k's tip path is arm 0's rotated, up to what the two rest shapes differ by: each
        # rest bone's difference b_k - R b_0 turned by at most the bone's turn angle.
        angle = 2 * np.arccos(np.clip(np.abs(turn0[..., 3]), 0, 1))
        b0 = np.diff(wp[0, i0], axis=0)
        bk = np.diff(wp[0, ik], axis=0)
        bound = (2 * np.sin(angle / 2) * np.linalg.norm(bk - b0 @ c.map.T, axis=1)[None]).sum(axis=1)
        gap = np.linalg.norm((tip - tip[0]) - (tip0 - tip0[0]) @ c.map.T, axis=1)
        assert np.all(gap <= bound + 1e-9)
    # Without --symmetry only arm 0 moves.
    plain, res0 = _squid_walk(None)
    i3 = _arm(plain, 3)
    assert np.ptp(res0["world_positions"][:, i3[-1]] - res0["world_positions"][:, 0], axis=0).max() < 1e-9


def test_phase_offsets_shift_each_copy_in_time():
    phase = 0.25
    squid, res = _squid_walk("auto", phase)
    plain, _ = _squid_walk("auto", 0.0)
    copies = symmetric_copies(squid, ARM)
    times = np.array([2.0, 3.0, 4.0])
    for k, c in enumerate(copies, start=1):
        ik = squid.skeleton.chain(list(c.joints))
        later = retarget.pose_at(squid, times)[1][:, ik]
        earlier = retarget.pose_at(plain, times - k * phase)[1][:, ik]
        assert np.abs(np.abs(np.sum(later * earlier, axis=-1)) - 1.0).max() < 1e-9
        same = retarget.pose_at(plain, times)[1][:, ik]
        assert np.abs(np.abs(np.sum(later * same, axis=-1)) - 1.0).max() > 1e-4  # it did shift


def _with_joint(skeleton, parent_name, name, offset):
    names = list(skeleton.names) + [name]
    parent = np.concatenate([skeleton.parent, [skeleton.index(parent_name)]])
    return Skeleton(names, parent, np.concatenate([skeleton.offset, [offset]]),
                    np.concatenate([skeleton.rest_rotation, [[0, 0, 0, 1.0]]]))


def test_chains_that_are_not_symmetric_are_not_taken():
    squid = load_target("squid")
    # A tentacle (12 joints) is never a copy of an arm; the fins' chain has its root on the axis.
    assert all(c.joints[0].startswith("arm") for c in symmetric_copies(squid, ARM))
    assert symmetric_copies(squid, ["mantle_2", "fin_l"]) == []
    assert [c.joints[0] for c in symmetric_copies(squid, [f"tentacle0_{i}" for i in range(12)])] == ["tentacle1_0"]
    # An arm with a bone 10 % of the chain longer, and an arm that branches, are left out.
    sk = squid.skeleton
    offset = sk.offset.copy()
    j = sk.index("arm5_4")
    offset[j] *= 1.0 + 0.1 * 0.426 / np.linalg.norm(offset[j])
    longer = Character("squid", Skeleton(sk.names, sk.parent, offset, sk.rest_rotation), modeling=squid.modeling)
    assert "arm5_0" not in {c.joints[0] for c in symmetric_copies(longer, ARM)}
    branched_sk = _with_joint(sk, "arm2_3", "sucker", [0.0, -0.01, 0.0])
    branched = Character("squid", branched_sk, modeling=np.concatenate([squid.modeling, [[0, 0, 0, 1.0]]]))
    taken = {c.joints[0] for c in symmetric_copies(branched, ARM)}
    assert "arm2_0" not in taken and len(taken) == 6
    # A copy never takes a chain another binding drives.
    assert "arm3_0" not in {c.joints[0] for c in symmetric_copies(squid, ARM, exclude=[f"arm3_{i}" for i in range(9)])}


def test_symmetry_options_on_the_command_line(tmp_path, capsys):
    from animesh.app.cli import main
    bind = ",".join(LEG) + "=" + ",".join(ARM)
    out = tmp_path / "sym.npz"
    assert main(["replay", "--stream", str(WALK), "--target", "squid", "--bind", bind, "--symmetry",
                 "--symmetry-phase", "0.1", "--out", str(out)]) == 0
    assert "symmetry: 7 copies of arm0_0..arm0_8" in capsys.readouterr().out
    project = tmp_path / "sym.animesh"
    assert main(["retarget", "--stream", str(WALK), "--target", "squid", "--bind", bind, "--symmetry",
                 "--out", str(project)]) == 0
    assert "8 bound chains" in capsys.readouterr().out
    # The project keeps the copies: arm 5 moves when the project is posed.
    from animesh.scenes.project import load_project
    saved = load_project(str(project))
    tips = retarget.pose_at(saved, np.linspace(0.0, 4.0, 9))[0][:, saved.skeleton.index("arm5_8")]
    assert np.ptp(tips, axis=0).max() > 0.05
    assert main(["replay", "--stream", str(WALK), "--target", "squid", "--bind", bind,
                 "--symmetry-phase", "0.1"]) == 2
    assert "--symmetry-phase needs --symmetry" in capsys.readouterr().err


def test_the_session_symmetry_op_makes_every_arm_follow_the_live_bound_one(small_squid):
    from animesh.app.session.core import Session, pose_rows
    from animesh.app.session.runner import run_commands
    from animesh.app.session.script import parse_script
    from animesh.systems.editing.log import EditLog
    seen = []
    s = Session()
    s.open_log(EditLog(small_squid))
    # Rotations alone (the root stays where it rests), so the arms can be compared with rest.
    script = [{"t": 0.0, "do": "source", "stream": "walk", "root_motion": "off"},
              {"t": 0.0, "do": "bind", "pairs": [",".join(LEG) + "=" + ",".join(ARM)]},
              {"t": 0.0, "do": "symmetry", "part": "arm0_3", "phase": 0.0},
              {"t": 0.5, "do": "symmetry", "part": "mantle_1"},
              {"t": 1.2, "do": "release", "part": "arm0_2"},
              {"t": 1.5, "do": "end"}]
    run_commands(s, parse_script(script), on_tick=lambda s: seen.append(pose_rows(s)))
    done = [e for e in s.entries if e["do"] == "symmetry" and e["ok"]]
    assert len(done) == 1 and len(done[0]["result"]["following"]) == 7
    assert any("no live chain runs through 'mantle_1'" in e.get("error", "") for e in s.entries)
    wp = np.array([p for p, _ in seen])
    wr = np.array([r for _, r in seen])
    # Releasing the bound arm releases its copies: every arm is back at rest.
    rest = forward_kinematics(s.character.skeleton, s.character.modeling)[0]
    for a in (0, 5):
        assert np.allclose(wp[-1, _arm(s.character, a)], rest[_arm(s.character, a)], atol=1e-9)
    cut = int(round(1.2 / s.dt))
    wp, wr = wp[:cut], wr[:cut]
    copies = {c.joints[0]: c for c in symmetric_copies(s.character, ARM)}
    i0 = _arm(s.character, 0)
    turn0 = quat.multiply(wr[1:, i0[:-1]], quat.conjugate(wr[1:2, i0[:-1]]))
    assert np.abs(turn0[..., :3]).max() > 0.05  # the bound arm moves
    for a in range(1, 8):
        ik = _arm(s.character, a)
        assert np.linalg.norm(wp[1:, ik[-1]] - wp[1, ik[-1]], axis=1).max() > 0.01
        r = quat.from_matrix(copies[f"arm{a}_0"].basis_rotation)
        turn = quat.multiply(wr[1:, ik[:-1]], quat.conjugate(wr[1:2, ik[:-1]]))
        expect = quat.multiply(r[None, None], quat.multiply(turn0, quat.conjugate(r)[None, None]))
        assert np.abs(np.abs(np.sum(turn * expect, axis=-1)) - 1.0).max() < 1e-9

