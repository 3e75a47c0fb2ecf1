"""Golden outputs: small fixed inputs replayed now give, at every tick, the joint positions and
rotations checked into tests/golden/golden_poses.npz (written by tests/golden/make_golden.py),
within animesh.scenes.golden's tolerance (1e-6 of the body size, 1e-6 rad), so the files hold on
any CPU. poses_sha256 is printed, not asserted: it is equal only on the machine and package
versions that wrote it. A change in numerics fails here until someone approves it by rerunning
the script and committing the diff."""
from __future__ import annotations

import json

import pytest

from support.golden_cases import CASES, GOLDEN, GOLDEN_POSES, RECORDING, run_case

from animesh.scenes.golden import compare_poses, load_cases

WANT = json.loads(GOLDEN.read_text())["cases"]
WANT_POSES = load_cases(GOLDEN_POSES)


def test_every_case_has_a_golden_entry():
    assert sorted(WANT) == sorted(CASES) == sorted(WANT_POSES)
    assert RECORDING.is_file()


@pytest.mark.parametrize("name", sorted(CASES))
def test_case_gives_its_golden_poses(name):
    want, got = WANT[name], run_case(name)
    want_pos, want_rot, body = WANT_POSES[name]
    same_bytes = "same bytes" if got["poses_sha256"] == want["poses_sha256"] else "other bytes (another CPU or versions?)"
    print(f"{name}: poses_sha256 {got['poses_sha256'][:16]} (golden {want['poses_sha256'][:16]}: {same_bytes})")
    assert got["ticks"] == want["ticks"]
    assert got["joint_names"] == want["joint_names"]
    cmp = compare_poses(want_pos, want_rot, got["positions"], got["rotations"], got["joint_names"], body)
    print(f"{name}: {cmp.summary()}")
    assert cmp.ok, (f"{name}: {cmp.summary()}\n  " + "\n  ".join(cmp.first_over)
                    + "\n(approve a change in numerics with tests/golden/make_golden.py)")
