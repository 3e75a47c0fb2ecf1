"""What a command does with the paths and numbers it is given, run as a user runs it (the real
CLI in its own process): it never writes over one of its inputs, an output it cannot write is one
line and status 2 with no partial file, numbers are read as the help writes them, and a refusal
names the bad value without echoing all of it."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from animesh.scenes.project import save_project
from support.fuzz import Worker, outcome
from support.paths import DATA, WALK
from support.project_character import character
from support.strokes import ellipse


@pytest.fixture(scope="module")
def worker():
    w = Worker()
    yield w
    w.close()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("outputs")
    shutil.copy(WALK, d / "x.bvh")
    shutil.copy(DATA / "gltf" / "Fox.glb", d / "x.glb")
    save_project(d / "p.animesh", character())
    (d / "ops.animesh").write_text("[]")
    (d / "session.animesh").write_text(json.dumps([{"t": 0, "do": "load", "target": "squid"}]))
    (d / "s.glb").write_text(json.dumps(ellipse().tolist()))
    os.symlink("x.bvh", d / "link.npz")
    return d


def _digest(folder):
    # The fuzz worker keeps its own .fuzz-* files in the folder it runs in.
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())
            if p.is_file() and not p.is_symlink() and not p.name.startswith(".fuzz")}


# (argv, the input it must not destroy)
OVERWRITES = [
    (["inspect", "x.bvh", "--poses", "x.bvh"], "x.bvh"),
    (["inspect", "x.glb", "--poses", "x.glb"], "x.glb"),
    (["inspect", "x.bvh", "--poses", "link.npz"], "x.bvh"),          # the same file through a link
    (["inspect", "x.bvh", "--poses", "./sub/../x.bvh"], "x.bvh"),   # the same path spelt otherwise
    (["replay", "--stream", "x.bvh", "--target", "squid", "--out", "x.bvh"], "x.bvh"),
    (["model", "--stroke", "s.glb", "--out", "s.glb"], "s.glb"),
    (["session", "--script", "session.animesh", "--out", "."], "session.animesh"),
    (["edit", "p.animesh", "--ops", "ops.animesh", "--out", "ops.animesh"], "ops.animesh"),
    (["export", "x.glb", "--out", "x.glb"], "x.glb"),
]


@pytest.mark.parametrize("argv,kept", OVERWRITES, ids=[" ".join(a) for a, _ in OVERWRITES])
def test_no_command_writes_over_its_own_input(worker, files, argv, kept):
    (files / "sub").mkdir(exist_ok=True)
    before = _digest(files)
    result = worker.run(argv, str(files), timeout=60)
    assert outcome(result) == "refused", result
    assert "input" in result["stderr"] and kept in result["stderr"], result["stderr"]
    assert _digest(files) == before  # nothing written, nothing replaced


def test_a_project_edited_in_place_is_replaced_whole(worker, tmp_path):
    # ``edit P --out P`` is the one rewrite a command makes on purpose: atomically, the log kept.
    save_project(tmp_path / "p.animesh", character())
    (tmp_path / "ops.json").write_text(json.dumps([{"op": "time_shift", "part": "j1", "seconds": 0.1}]))
    result = worker.run(["edit", "p.animesh", "--ops", "ops.json", "--out", "p.animesh"], str(tmp_path), timeout=60)
    assert outcome(result) == "ok", result
    assert "1 operations in the log" in result["stdout"]


def test_an_output_beside_the_input_is_still_written(worker, files):
    result = worker.run(["inspect", "x.bvh", "--poses", "x_poses.npz"], str(files), timeout=60)
    assert outcome(result) == "ok", result
    with np.load(files / "x_poses.npz") as z:
        assert z["world_positions"].shape[0] > 100


# Numbers as the help writes them: ASCII digits, no spaces, no digit separators, no other scripts.
NUMBERS = [" 5 ", "1_0", "\u0665", "\u0661.\u0665", "5\u00a0", "0x10", "1e", "--5"]


@pytest.mark.parametrize("text", NUMBERS, ids=[repr(t) for t in NUMBERS])
def test_numbers_are_parsed_strictly(worker, files, text):
    for argv in (["match", "--source", "walk@1", "--target", "squid", "--top", text],
                 ["replay", "--stream", "walk", "--target", "squid", "--dt", text]):
        result = worker.run(argv, str(files), timeout=60)
        assert outcome(result) == "refused", (argv, result)
        assert "--top" in result["stderr"] or "--dt" in result["stderr"], result["stderr"]


def test_a_prefix_of_an_option_is_not_that_option(worker, files):
    result = worker.run(["replay", "--stream", "walk", "--tar", "squid", "--json"], str(files), timeout=60)
    assert outcome(result) == "refused", result
    assert "--tar" in result["stderr"] or "--target" in result["stderr"]


def test_plain_numbers_still_work(worker, files):
    result = worker.run(["match", "--source", "walk@1", "--target", "squid", "--top", "3", "--json"],
                        str(files), timeout=60)
    assert outcome(result) == "ok", result
    assert len(json.loads(result["stdout"])["candidates"]) == 3


def test_refusals_name_a_long_value_in_a_short_line(worker, files):
    names = ",".join(f"joint{k}" for k in range(50_000))
    for argv in (["match", "--source", "walk@1", "--target", "squid", "--source-joints", names],
                 ["inspect", "x.bvh", "--poses", "a" * 300 + ".npz"],
                 ["replay", "--stream", "walk", "--target", "squid", "--dt", "9" * 5000]):
        result = worker.run(argv, str(files), timeout=60)
        assert outcome(result) == "refused", (argv[:3], result["stderr"][:300])
        line = result["stderr"].strip()
        assert len(line) <= 260, (argv[:3], len(line))
        assert argv[-2] in line  # the option is named


def test_names_the_file_system_refuses_are_one_line(worker, files):
    long_path = "/".join(["d" * 200] * 25) + "/x.npz"  # 5 000 characters
    for out in ("n" * 5000 + ".npz", long_path):
        result = worker.run(["inspect", "x.bvh", "--poses", out], str(files), timeout=60)
        assert outcome(result) == "refused", result
        assert "limit" in result["stderr"]


def _cli(argv, cwd, stdout=subprocess.PIPE):
    return subprocess.run([sys.executable, "-m", "animesh.app.cli", *argv], cwd=cwd, stdout=stdout,
                          stderr=subprocess.PIPE, text=True, timeout=300)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_stdout_on_a_full_device_is_one_line(files):
    with open("/dev/full", "w") as full:
        r = _cli(["inspect", "x.bvh", "--json"], files, stdout=full)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "No space left" in lines[0], r.stderr


def test_a_vanished_working_folder_is_one_line(files, tmp_path):
    gone = tmp_path / "gone"
    gone.mkdir()
    # The child starts inside the folder, which is removed before it runs anything.
    code = ("import os, sys; os.rmdir(sys.argv[1]); from animesh.app.cli import main; "
            "sys.exit(main(['inspect', sys.argv[2], '--poses', 'o.npz']))")
    r = subprocess.run([sys.executable, "-c", code, str(gone), str(files / "x.bvh")], cwd=gone,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "working folder" in r.stderr


def test_no_warning_text_reaches_stderr_without_verbose(tmp_path):
    # A command whose work makes numpy warn (log of a negative number), registered beside the
    # real ones, in a process of its own as a user runs it: without --verbose the user sees its
    # result only; with it, the warning too.
    support = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    code = ("import sys; sys.path.insert(0, sys.argv[1]); from animesh.app import cli; "
            "cli.COMMANDS['warns'] = ('support.warning_command', 'add_arguments', 'run', 'warns'); "
            "sys.exit(cli.main(sys.argv[2:]))")
    quiet = subprocess.run([sys.executable, "-c", code, support, "warns"], cwd=tmp_path,
                           capture_output=True, text=True, timeout=300)
    assert quiet.returncode == 0 and quiet.stdout.strip() == "nan" and quiet.stderr == "", quiet
    loud = subprocess.run([sys.executable, "-c", code, support, "warns", "--verbose"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert loud.returncode == 0 and "RuntimeWarning" in loud.stderr, loud


def test_gltf_buffers_stay_inside_the_files_folder(worker, tmp_path):
    src = DATA / "gltf" / "blender_io_03_skinned_cylinder"
    inner = tmp_path / "upload"
    inner.mkdir()
    doc = json.loads((src / "03_skinned_cylinder.gltf").read_text())
    shutil.copy(src / "03_skinned_cylinder.bin", tmp_path / "outside.bin")
    doc["buffers"][0]["uri"] = "../outside.bin"
    (inner / "c.gltf").write_text(json.dumps(doc))
    refused = worker.run(["inspect", "upload/c.gltf"], str(tmp_path), timeout=60)
    assert outcome(refused) == "refused", refused
    assert "outside the glTF's folder" in refused["stderr"] and "--allow-outside" in refused["stderr"]
    allowed = worker.run(["inspect", "upload/c.gltf", "--allow-outside", "--json"], str(tmp_path), timeout=60)
    assert outcome(allowed) == "ok", allowed
    # A buffer in a folder below the glTF's is its own.
    (inner / "bin").mkdir()
    shutil.copy(src / "03_skinned_cylinder.bin", inner / "bin" / "c.bin")
    doc["buffers"][0]["uri"] = "bin/c.bin"
    (inner / "c.gltf").write_text(json.dumps(doc))
    assert outcome(worker.run(["inspect", "upload/c.gltf"], str(tmp_path), timeout=60)) == "ok"


# Routes that can never work are refused before the recording file is made.
NEVER_RECORDS = [
    (["record", "--device", "osceleton", "--listen", "1.2.3.4", "--seconds", "1", "--out", "r.mcap"], "cannot listen"),
    (["record", "--device", "osceleton", "--listen", "nosuch.invalid", "--seconds", "1", "--out", "r.mcap"],
     "cannot listen"),
    (["record", "--device", "vmc", "--listen", "::1", "--seconds", "1", "--out", "r.mcap"], "cannot listen"),
    (["record", "--device", "serial:/dev/null", "--seconds", "1", "--out", "r.mcap"], "not a serial port"),
    (["record", "--device", "serial:/dev/zero", "--seconds", "1", "--out", "r.mcap"], "not a serial port"),
    (["record", "--device", "leap-playback:/dev/zero", "--seconds", "1", "--out", "r.mcap"], "not a regular file"),
]


@pytest.mark.parametrize("argv,needle", NEVER_RECORDS, ids=[" ".join(a[:5]) for a, _ in NEVER_RECORDS])
def test_a_recording_that_cannot_start_leaves_no_file(worker, tmp_path, argv, needle):
    result = worker.run(argv, str(tmp_path), timeout=60)
    assert outcome(result) == "refused", result
    assert needle in result["stderr"], result["stderr"]
    assert not (tmp_path / "r.mcap").exists()


def test_a_recording_that_runs_out_of_room_keeps_what_it_wrote(tmp_path):
    import resource
    import signal

    def limited():  # the file may not grow past 20 kB: what a full disk does to a write
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    shutil.copy(Path(__file__).parents[1] / "golden" / "leap_wave.mcap", tmp_path / "in.mcap")
    r = subprocess.run([sys.executable, "-m", "animesh.app.cli", "record", "--device", "recording:in.mcap",
                        "--out", "out.mcap", "--quiet"], cwd=tmp_path, preexec_fn=limited,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "cannot write out.mcap" in line and "kept" in line, line
    from animesh.devices.recording import read_recording
    rec = read_recording(tmp_path / "out.mcap")
    assert sum(len(frames) for _, frames in rec.streams.values()) > 10


def _mcap(records) -> bytes:
    from mcap.data_stream import RecordBuilder
    from mcap.records import Footer, Header
    magic = b"\x89MCAP0\r\n"
    b = RecordBuilder()
    Header(profile="", library="test").write(b)
    for rec in records:
        rec.write(b)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(b)
    return magic + b.end() + magic


def test_a_recording_chunk_inflates_no_further_than_it_declares(worker, tmp_path):
    import zstandard
    from mcap.records import Chunk
    z = zstandard.ZstdCompressor(level=1).compressobj()
    data = b"".join(z.compress(bytes(1 << 20)) for _ in range(64)) + z.flush()  # 64 MiB of zeros
    (tmp_path / "bomb.mcap").write_bytes(_mcap([Chunk(message_start_time=0, message_end_time=0,
                                                      uncompressed_size=1024, uncompressed_crc=0,
                                                      compression="zstd", data=data)]))
    result = worker.run(["inspect", "bomb.mcap"], str(tmp_path), timeout=60)
    assert outcome(result) == "refused", result
    assert "declares 1024 bytes and inflates to more" in result["stderr"]


def test_a_recording_topology_past_the_joint_ceiling_is_one_line(worker, tmp_path):
    from mcap.records import Channel, Message
    topo = {"format": "animesh.topology/1", "joints": [f"j{k}" for k in range(40_000)],
            "parents": [-1] + list(range(39_999)), "offsets": [[0, 0.01, 0]] * 40_000}
    (tmp_path / "wide.mcap").write_bytes(_mcap([
        Channel(id=1, schema_id=0, topic="/s/topology", message_encoding="json", metadata={}),
        Message(channel_id=1, sequence=0, log_time=0, publish_time=0, data=json.dumps(topo).encode())]))
    result = worker.run(["inspect", "wide.mcap"], str(tmp_path), timeout=60)
    assert outcome(result) == "refused", result
    assert "more than 10000 joints" in result["stderr"]
