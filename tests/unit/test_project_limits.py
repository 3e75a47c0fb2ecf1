"""What a project zip may declare: damaged members, .npy headers and zip sizes that
lie, manifests of the wrong shape — each one FormatError line, refused before anything big is
inflated or allocated."""
import io
import json
import resource
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from animesh.engine.errors import FormatError
from animesh.scenes.project import MAX_RATIO, open_project, save_project
from support.project_character import character


@pytest.fixture
def project(tmp_path):
    p = tmp_path / "a.animesh"
    save_project(p, character())
    return p


def _rewrite(src, dst, change):
    """``src`` zipped again with ``change(name, bytes) -> bytes`` applied to every member."""
    z = zipfile.ZipFile(src)
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as out:
        for info in z.infolist():
            out.writestr(info.filename, change(info.filename, z.read(info.filename)))
    return dst


def _npy_with_header(member: bytes, header: str) -> bytes:
    n = int.from_bytes(member[8:10], "little")
    body = header.encode("latin1")
    body += b" " * (-(10 + len(body) + 1) % 64) + b"\n"
    return member[:8] + len(body).to_bytes(2, "little") + body + member[10 + n:]


def test_a_member_with_a_bad_crc_is_named(project, tmp_path):
    data = bytearray(project.read_bytes())
    info = zipfile.ZipFile(project).getinfo("skin/rest_vertices.npy")
    at = info.header_offset + 30 + len(info.filename) + len(info.extra) + info.compress_size // 2
    data[at] ^= 0xFF
    bad = tmp_path / "crc.animesh"
    bad.write_bytes(bytes(data))
    with pytest.raises(FormatError, match=r"skin/rest_vertices.npy: damaged zip member \((BadZipFile|error)"):
        open_project(bad)


def test_a_header_declaring_four_trillion_elements_is_refused_before_allocating(project, tmp_path):
    bad = _rewrite(project, tmp_path / "big.animesh", lambda n, b: _npy_with_header(
        b, "{'descr': '<f8', 'fortran_order': False, 'shape': (4000000000000,), }") if n == "tracks/0/times.npy" else b)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(FormatError, match=r"tracks/0/times.npy: header declares shape \(4000000000000,\)"):
        open_project(bad)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 100_000  # KiB: nothing like 32 TB


def test_a_header_that_disagrees_with_the_manifest_or_holds_objects(project, tmp_path):
    bad = _rewrite(project, tmp_path / "shape.animesh", lambda n, b: _npy_with_header(
        b, "{'descr': '<f8', 'fortran_order': False, 'shape': (7, 3), }") if n == "skeleton/offset.npy" else b)
    with pytest.raises(FormatError, match=r"skeleton/offset.npy: shape \(7, 3\), expected \(6, 3\)"):
        open_project(bad)
    bad = _rewrite(project, tmp_path / "obj.animesh", lambda n, b: _npy_with_header(
        b, "{'descr': '|O', 'fortran_order': False, 'shape': (6, 3), }") if n == "skeleton/offset.npy" else b)
    with pytest.raises(FormatError, match="holds Python objects"):
        open_project(bad)


def test_a_zip_bomb_member_is_refused_from_its_declared_sizes(project, tmp_path, monkeypatch):
    zeros = io.BytesIO()
    np.save(zeros, np.zeros(50_000_000))  # 400 MB of zeros deflate to 0.4 MB
    bad = _rewrite(project, tmp_path / "bomb.animesh",
                   lambda n, b: zeros.getvalue() if n == "tracks/0/times.npy" else b)
    opened = []
    real_open = zipfile.ZipFile.open

    def recording_open(self, name, *args, **kwargs):
        opened.append(name.filename if isinstance(name, zipfile.ZipInfo) else name)
        return real_open(self, name, *args, **kwargs)

    monkeypatch.setattr(zipfile.ZipFile, "open", recording_open)
    with pytest.raises(FormatError, match=f"more than {MAX_RATIO}:1"):
        open_project(bad)
    assert "tracks/0/times.npy" not in opened  # refused from the directory, nothing inflated


def test_a_forged_declared_size_is_refused(project, tmp_path):
    data = bytearray(project.read_bytes())
    name = b"modeling.npy"
    entry = data.find(b"PK\x01\x02")  # the central directory: one entry per member
    while data[entry + 46:entry + 46 + len(name)] != name:
        entry = data.find(b"PK\x01\x02", entry + 4)
        assert entry >= 0
    data[entry + 24:entry + 28] = (1 << 30).to_bytes(4, "little")  # its uncompressed size: 1 GiB
    bad = tmp_path / "forged.animesh"
    bad.write_bytes(bytes(data))
    with pytest.raises(FormatError, match="modeling.npy: declares 1073741824 bytes"):
        open_project(bad)


@pytest.mark.parametrize("change,needle", [
    (lambda m: m["character"]["skeleton"].update(names=7), "character.skeleton.names: expected a list, got 7"),
    (lambda m: m["character"]["chains"][0].update(target_joints=["j0", 5]),
     "character.chains[0].target_joints[1]: expected a string, got 5"),
    (lambda m: m["character"]["chains"][0].update(time_offset=float("inf")),
     "character.chains[0].time_offset: expected a finite number, got inf"),
    (lambda m: m["character"]["chains"][0].update(chain_id=2 ** 40), "chain_id: expected a whole number"),
    (lambda m: m["character"]["chains"][0].update(layer=True), "layer: expected a whole number, got true"),
    (lambda m: m["character"].update(skin=[]), "character.skin: expected an object, got a list"),
    (lambda m: m["character"]["tracks"][0].pop("times"), "character.tracks[0].times: missing"),
    (lambda m: m.update(edit_log={"ops": 3}), "edit_log.ops: expected a list, got 3"),
    (lambda m: m["character"].update(meta={"warnings": 1}), "character.meta.warnings: expected a list, got 1"),
    (lambda m: m["character"]["skeleton"]["parent"].__setitem__(1, 62000),
     "character.skeleton.parent[1]: expected a whole number from -1 to 32767, got 62000"),
])
def test_manifests_of_the_wrong_shape_are_named(project, tmp_path, change, needle):
    def edit(name, b):
        if name != "manifest.json":
            return b
        m = json.loads(b)
        change(m)
        return json.dumps(m).encode()
    bad = _rewrite(project, tmp_path / "m.animesh", edit)
    with pytest.raises(FormatError) as e:
        open_project(bad)
    assert needle in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_a_bomb_stays_under_a_small_address_space(project, tmp_path):
    """The same refusal holds in a process limited to 1.5 GiB of address space (no MemoryError)."""
    bad = _rewrite(project, tmp_path / "big.animesh", lambda n, b: _npy_with_header(
        b, "{'descr': '<f8', 'fortran_order': False, 'shape': (4000000000000,), }") if n == "modeling.npy" else b)
    code = ("import sys\nfrom animesh.app import cli\nsys.exit(cli.main(['inspect', sys.argv[1]]))")
    proc = subprocess.run(["prlimit", f"--as={3 << 29}", sys.executable, "-c", code, str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "shape (4000000000000,)" in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def _npy(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


@pytest.mark.parametrize("member,value,needle", [
    ("skin/inverse_bind.npy", np.zeros((6, 4, 4)), "skin inverse_bind[0] is a singular matrix"),
    ("modeling.npy", np.zeros((6, 4)), "modeling holds a zero quaternion"),
    ("skeleton/offset.npy", np.full((6, 3), np.nan), "non-finite rest transforms"),  # the Skeleton checks it
    ("tracks/0/times.npy", np.zeros(20), "tracks[0]: times must rise"),
    ("chains/0/params.npy", np.full(5, np.inf), "chains[0] params holds a value that is not finite"),
])
def test_arrays_no_saved_character_can_hold_are_refused(project, tmp_path, member, value, needle):
    bad = _rewrite(project, tmp_path / "v.animesh", lambda n, b: _npy(value) if n == member else b)
    with pytest.raises(FormatError) as e:
        open_project(bad)
    assert needle in str(e.value), str(e.value)


def test_a_header_that_does_not_parse_is_refused(project, tmp_path):
    bad = _rewrite(project, tmp_path / "tok.animesh", lambda n, b: _npy_with_header(
        b, "{'descr': '<f8', 'fortran_order': False, 'shape': (6,") if n == "skeleton/offset.npy" else b)
    with pytest.raises(FormatError, match="skeleton/offset.npy: not a readable .npy array"):
        open_project(bad)
