"""The fuzz harness in CI: a fixed-seed campaign of mutated files (glTF and project
manifests mutated by structure, BVH, GLB, MCAP and zip by bytes) and command lines generated
from the parser's own definitions, each case the real CLI in its own process under
``prlimit --as`` and a time limit. Any outcome but ``ok`` and ``refused`` fails the test; the
long run is ``python -m animesh.benchmarks.fuzz_long``."""
import json
import signal

from support.fuzz import OK_OUTCOMES, Worker, campaign, outcome
from support.fuzz_args import REFUSALS_ONLY, subcommands

SEED = 16


def test_the_judge_fails_everything_but_ok_and_one_line_refusals():
    base = {"rc": 2, "signal": None, "stdout": "", "stderr": "animesh x: bad thing\n"}
    assert outcome(base) == "refused"
    assert outcome(dict(base, rc=0, stderr="")) == "ok"
    for changed, want in ((dict(stderr="animesh x: internal error: KeyError: 'a' (set ANIMESH_DEBUG=1)\n", rc=1),
                           "internal-error"),
                          (dict(stderr="Traceback (most recent call last):\n  File ...\nValueError: x\n", rc=1),
                           "traceback"),
                          (dict(stderr="animesh x: internal error: MemoryError: Unable to allocate 132. GiB\n", rc=1),
                           "memory"),
                          (dict(stderr="", rc=2), "not-one-line"),
                          (dict(stderr="warning: a\nanimesh x: bad\n"), "not-one-line"),
                          (dict(rc=1), "exit-1"), (dict(rc=None, signal=signal.SIGSEGV), "crash"),
                          (dict(rc=None, signal=signal.SIGALRM), "timeout")):
        assert outcome(dict(base, **changed)) == want not in OK_OUTCOMES


def test_a_case_over_its_time_limit_is_a_timeout(tmp_path):
    w = Worker()
    try:
        r = w.run(["record", "--device", "osceleton", "--port", "0", "--seconds", "60", "--out", "r.mcap"],
                  str(tmp_path), timeout=1.0)
    finally:
        w.close()
    assert outcome(r) == "timeout" and r["seconds"] < 60  # cut at its limit, not run to its own 60 s end


def test_fixed_seed_campaign_keeps_the_bad_input_contract(tmp_path):
    report = campaign(SEED, n_files=200, n_args=100, workdir=tmp_path, workers=2)
    summary = report.summary()
    assert report.failures == [], json.dumps(report.failures[:10], indent=1)
    assert summary["cases"] == 300
    # Both sides of the contract are exercised: valid runs that succeed, bad ones refused.
    assert report.counts["ok"] >= 30 and report.counts["refused"] >= 100, summary
    roles = {k.split(":")[1] for k in summary["by_kind"] if k.startswith("file:")}
    assert roles == {"bvh", "gltf", "glb", "leap", "mcap", "project", "ops", "stroke", "script"}
    commands = {k.split(":")[1] for k in summary["by_kind"] if k.startswith("args:")}
    assert commands == set(subcommands()), commands
    assert all(report.by_kind[f"args:{c}"]["refused"] for c in REFUSALS_ONLY)
