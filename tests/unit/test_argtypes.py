"""Argument types (app/argtypes.py): every value checked where it is parsed."""
import argparse
import math
import os

import pytest

from animesh.app import argtypes
from animesh.app.cli import build_parser
from animesh.engine.errors import UserError


def _actions():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sp in sub.choices.items():
        for action in sp._actions:
            yield name, action


def test_no_command_takes_a_bare_float_or_int():
    """float("nan") and int("70000") parse: every number goes through a checked type instead."""
    bare = [f"{name} {'/'.join(a.option_strings) or a.dest}" for name, a in _actions() if a.type in (float, int)]
    assert bare == []


def test_every_output_path_is_checked_before_work():
    unchecked = [f"{name} {'/'.join(a.option_strings)}" for name, a in _actions()
                 if a.dest in ("out", "poses") and a.type is None]
    assert unchecked == []


@pytest.mark.parametrize("text", ["nan", "inf", "-inf", "-1", "1001", "x", "", "1e999"])
def test_finite_float_refuses(text):
    with pytest.raises(argparse.ArgumentTypeError):
        argtypes.finite_float(0, 1000)(text)


def test_finite_float_bounds():
    t = argtypes.finite_float(0, 10, lo_open=True)
    assert t("10") == 10.0 and t("1e-300") == 1e-300
    with pytest.raises(argparse.ArgumentTypeError, match="more than 0"):
        t("0")
    assert math.isclose(argtypes.finite_float(-1, 1)("-1"), -1.0)


@pytest.mark.parametrize("text,ok", [("0", True), ("65535", True), ("70000", False), ("-1", False), ("1.5", False),
                                     ("0x10", False)])
def test_port(text, ok):
    if ok:
        assert argtypes.port()(text) == int(text)
    else:
        with pytest.raises(argparse.ArgumentTypeError):
            argtypes.port()(text)


@pytest.mark.parametrize("text,ok", [("127.0.0.1", True), ("::1", True), ("localhost", True), ("my-host.lan", True),
                                     ("bogus..host", False), ("-x", False), ("", False), ("999.1.1.1", False),
                                     ("a" * 64 + ".com", False), ("exa mple", False)])
def test_host(text, ok):
    if ok:
        assert argtypes.host()(text) == text
    else:
        with pytest.raises(argparse.ArgumentTypeError):
            argtypes.host()(text)


def test_channel_order_size_and_times():
    assert argtypes.channel_order()("zxy") == "ZXY"
    for bad in ("QQQ", "XXY", "XY", "XYZW"):
        with pytest.raises(argparse.ArgumentTypeError):
            argtypes.channel_order()(bad)
    assert argtypes.image_size()("96X72") == "96x72"
    for bad in ("100000x100000", "63x48", "64x-48", "abc", "64x48x3"):
        with pytest.raises(argparse.ArgumentTypeError):
            argtypes.image_size()(bad)
    assert argtypes.times_list()("0,0.5,1") == "0,0.5,1"
    for bad in ("-1,1e308", "nan", "", ",,", ",".join(["0"] * (argtypes.MAX_TIMES + 1))):
        with pytest.raises(argparse.ArgumentTypeError):
            argtypes.times_list()(bad)


def test_output_paths(tmp_path):
    out = argtypes.output_file(".glb", ".bvh")
    assert out(str(tmp_path / "a.glb")) == str(tmp_path / "a.glb")
    (tmp_path / "d.glb").mkdir()
    for bad, why in ((str(tmp_path / "a.fbx"), "must end in"), (str(tmp_path / "d.glb"), "is a folder"),
                     (str(tmp_path / "no" / "a.glb"), "does not exist"), ("/proc/nope.glb", "cannot write")):
        with pytest.raises(argparse.ArgumentTypeError, match=why):
            out(bad)
    assert argtypes.output_file(".glb", new_folder=True)(str(tmp_path / "no" / "a.glb"))
    assert not (tmp_path / "no").exists()  # checking makes nothing
    (tmp_path / "f").write_text("x")
    with pytest.raises(argparse.ArgumentTypeError, match="is a file"):
        argtypes.output_dir()(str(tmp_path / "f"))
    assert argtypes.output_dir()(str(tmp_path / "new" / "deeper"))
    assert [p for p in os.listdir(tmp_path) if p.startswith(".animesh-probe")] == []


def test_budget():
    argtypes.check_budget(10, 10, 100, "x", "y")
    with pytest.raises(UserError, match="over the limit of 100 .smaller."):
        argtypes.check_budget(11, 10, 100, "ticks", "smaller")
