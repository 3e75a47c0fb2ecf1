"""Every way the bad-input contract was seen to break, run as a user runs it: the real CLI in
its own process under an address-space limit (``prlimit --as``, the fuzz harness's worker). Each
must end with one line on stderr and exit 2 (or, where the input is valid, exit 0), quickly,
and within the memory limit."""
import io
import json
import zipfile

import numpy as np
import pytest

from animesh.devices.leap import LeapPlaybackSource, leap_topology
from animesh.devices.recording import RecordingWriter
from animesh.scenes.project import save_project
from support.fuzz import Worker, outcome
from support.paths import DATA
from support.project_character import character

LIMIT = 3 << 30  # bytes of address space per command: far below what the old blow-ups asked for


@pytest.fixture(scope="module")
def worker():
    w = Worker(LIMIT)
    yield w
    w.close()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad_input")
    save_project(d / "p.animesh", character())
    (d / "a_folder.glb").mkdir()
    (d / "a_file").write_text("not a folder")
    # A walk whose two frames are a day apart: replaying it at 1/120 s would be 10 million ticks.
    lines = (DATA / "pybvh_standard_skeleton.bvh").read_text().splitlines()
    head = "\n".join(lines[:lines.index("MOTION")])
    n_channels = sum(int(ln.split()[1]) for ln in head.splitlines() if ln.strip().startswith("CHANNELS"))
    (d / "slow.bvh").write_text(head + "\nMOTION\nFrames: 2\nFrame Time: 86400\n"
                                + "\n".join([" ".join(["0"] * n_channels)] * 2) + "\n")
    # A Leap recording whose left hand is out of view in its first frame (the squid's default
    # bindings then name an absent chain).
    with RecordingWriter(d / "leap.mcap") as w:
        w.add_stream("leap", leap_topology())
        for fr in LeapPlaybackSource(str(DATA / "leap" / "leapjs-playback_wave.json")).frames():
            w.write_frame("leap", fr)
    # Project zips: a member with a bad CRC, a .npy declaring 4e12 elements, a 400 MB zero member.
    src = (d / "p.animesh").read_bytes()
    z = zipfile.ZipFile(io.BytesIO(src))
    info = z.getinfo("skin/rest_vertices.npy")
    crc = bytearray(src)
    crc[info.header_offset + 30 + len(info.filename) + len(info.extra) + info.compress_size // 2] ^= 0xFF
    (d / "crc.animesh").write_bytes(bytes(crc))

    def rezip(name, change):
        with zipfile.ZipFile(d / name, "w", zipfile.ZIP_DEFLATED) as out:
            for i in z.infolist():
                out.writestr(i.filename, change(i.filename, z.read(i.filename)))
    header = b"{'descr': '<f8', 'fortran_order': False, 'shape': (4000000000000,), }"
    header += b" " * (117 - len(header)) + b"\n"

    def huge(name, b):
        n = int.from_bytes(b[8:10], "little")
        return b[:8] + len(header).to_bytes(2, "little") + header + b[10 + n:] if name == "tracks/0/times.npy" else b
    rezip("huge_header.animesh", huge)
    zeros = io.BytesIO()
    np.save(zeros, np.zeros(50_000_000))
    rezip("bomb.animesh", lambda name, b: zeros.getvalue() if name == "tracks/0/times.npy" else b)
    doc = json.loads((DATA / "gltf" / "SimpleSkin.gltf").read_text())
    doc["nodes"][1]["scale"] = [0, 0, 0]
    (d / "zero_scale.gltf").write_text(json.dumps(doc))
    (d / "far_stroke.json").write_text(json.dumps([[1e308, 0.0]] + [[0.1 * k, 0.2 * (k % 2)] for k in range(9)]))
    return d


# (argv, what the one line must name); paths are relative to the fixture folder.
REFUSED = [
    ([], "give a command"),
    (["export", "squid", "--out", "x.glb", "--fps", "nan"], "--fps"),
    (["export", "squid", "--out", "x.glb", "--fps", "inf"], "--fps"),
    (["export", "squid", "--out", "x.glb", "--fps", "1e9"], "--fps"),
    (["export", "squid", "--stream", "walk", "--out", "x.glb", "--duration", "nan"], "--duration"),
    (["export", "squid", "--stream", "walk", "--out", "x.glb", "--duration", "inf"], "--duration"),
    (["export", "squid", "--stream", "walk", "--out", "x.glb", "--duration=-1"], "--duration"),
    (["export", "squid", "--stream", "walk", "--out", "x.glb", "--duration", "1e9"], "--duration"),
    (["export", "squid", "--stream", "walk", "--out", "x.glb", "--duration", "100000", "--fps", "1000"], "keys"),
    (["export", "squid", "--stream", "walk", "--out", "x.glb", "--duration", "5000", "--fps", "100"],
     "over the limit"),  # 500k keys of 100-odd joints: under the key count, over the poses held
    (["export", "squid", "--out", "x.bvh", "--channel-order", "QQQ"], "--channel-order"),
    (["export", "squid", "--out", "/proc/nope/x.glb"], "cannot write"),
    (["export", "squid", "--out", "a_folder.glb"], "is a folder"),
    (["record", "--device", "osceleton", "--port", "70000", "--out", "r.mcap"], "--port"),
    (["record", "--device", "osceleton", "--seconds", "nan", "--out", "r.mcap"], "--seconds"),
    (["record", "--device", "osceleton", "--seconds=-1", "--out", "r.mcap"], "--seconds"),
    (["record", "--device", "osceleton", "--listen", "bogus..host", "--seconds", "0.1", "--out", "r.mcap"],
     "--listen"),
    (["demo", "--headless", "--seconds", "nan"], "--seconds"),
    (["demo", "--headless", "--out", "a_file"], "is a file"),
    (["demo", "--headless", "--size", "100000x100000"], "--size"),
    (["demo", "--headless", "--size", "4096x4096", "--seconds", "60", "--fps", "60"], "over the limit"),
    (["replay", "--stream", "walk", "--target", "squid", "--dt", "1e-7"], "--dt"),
    (["replay", "--stream", "slow.bvh", "--target", "slow.bvh", "--bind", "Hips,Spine,Spine1=Hips,Spine,Spine1"],
     "over the limit"),
    (["match", "--source", "walk@1", "--target", "squid", "--top", "0"], "--top"),
    (["pose", "p.animesh", "--times=-1,1e308"], "--times"),
    (["inspect", "crc.animesh"], "damaged zip member"),
    (["inspect", "huge_header.animesh"], "shape (4000000000000,)"),
    (["inspect", "bomb.animesh"], "more than 100:1"),
    (["inspect", "zero_scale.gltf"], "nodes[1].scale: zero scale"),
    (["model", "--stroke", "far_stroke.json", "--out", "part.glb"], "beyond ±1000 m"),
    (["replay", "--stream", "leap.mcap", "--target", "squid",
      "--bind", "left_palm,left_index_mcp,left_index_pip=tentacle0_0,tentacle0_1,tentacle0_2"],
     "absent in every frame"),
]


@pytest.mark.parametrize("argv,needle", REFUSED, ids=[" ".join(a)[:60] or "(no command)" for a, _ in REFUSED])
def test_bad_input_is_one_line_and_status_2_within_limits(worker, files, argv, needle):
    result = worker.run(argv, str(files), timeout=60)
    assert outcome(result) == "refused", result
    assert needle in result["stderr"], result["stderr"]  # within the 60 s limit: outcome() says "timeout" past it


def test_a_valid_leap_recording_replays_onto_the_squid(worker, files):
    result = worker.run(["replay", "--stream", "leap.mcap", "--target", "squid", "--json"], str(files), timeout=60)
    assert outcome(result) == "ok", result
    out = json.loads(result["stdout"])
    assert out["ticks"] > 100 and len(out["bindings"]) == 1
    assert any("left_palm" in w and "left out" in w for w in out["warnings"]), out["warnings"]  # the absent hand
