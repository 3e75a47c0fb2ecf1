"""What setup installs is what was tested: every dependency in pyproject.toml has a compatible
range bounded below its next major, and the lock files setup.sh installs from pin every
dependency (and the test extra's) to one exact version inside that range, the same in both."""
from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from packaging.markers import Marker
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[2]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
RUNTIME = [Requirement(r) for r in PROJECT["dependencies"]]
TEST = [Requirement(r) for r in PROJECT["optional-dependencies"]["test"]]


def read_lock(name: str) -> dict[str, list[tuple[str, Marker | None]]]:
    """A lock file: package → [(exact version, environment marker or None)]."""
    pins: dict[str, list[tuple[str, Marker | None]]] = {}
    for line in (ROOT / name).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        req = Requirement(line)
        (spec,) = req.specifier
        assert spec.operator == "==", f"{name}: {line} is not an exact pin"
        pins.setdefault(canonicalize_name(req.name), []).append((spec.version, req.marker))
    return pins


@pytest.mark.parametrize("req", RUNTIME + TEST, ids=str)
def test_every_range_is_bounded_below_the_next_major(req):
    assert any(s.operator == "<" for s in req.specifier) and any(s.operator == ">=" for s in req.specifier), \
        f"{req}: give a lower bound and an upper bound on the major"


@pytest.mark.parametrize("lock,reqs", [("requirements.lock", RUNTIME), ("requirements-test.lock", RUNTIME + TEST)])
def test_the_lock_pins_every_dependency_inside_its_range(lock, reqs):
    pins = read_lock(lock)
    for req in reqs:
        got = pins.get(canonicalize_name(req.name))
        assert got, f"{lock} does not pin {req.name}"
        for version, _ in got:
            assert req.specifier.contains(version, prereleases=True), f"{lock}: {req.name}=={version} outside {req}"


def test_both_locks_agree_on_every_package_they_share():
    runtime, test = read_lock("requirements.lock"), read_lock("requirements-test.lock")
    assert set(runtime) <= set(test)
    for name, pins in runtime.items():
        assert sorted(map(str, pins)) == sorted(map(str, test[name])), name

