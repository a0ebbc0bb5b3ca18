"""The install lock (``requirements.lock``, written by ``make lock``) covers pyproject.toml."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;#]+)\s*$")


def lock_pins() -> dict[str, Version]:
    pins: dict[str, Version] = {}
    for n, line in enumerate((ROOT / "requirements.lock").read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        m = PIN.match(line)
        assert m, f"requirements.lock:{n}: {line!r} is not an exact pin name==version"
        name = canonicalize_name(m.group(1))
        assert name not in pins, f"requirements.lock:{n}: {name} pinned twice"
        pins[name] = Version(m.group(2))
    return pins


def test_every_dependency_of_pyproject_is_pinned_within_its_range():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = [Requirement(r) for r in project["dependencies"]]
    for extra in ("dev", "ray"):  # make install installs both
        reqs += [Requirement(r) for r in project["optional-dependencies"][extra]]
    pins = lock_pins()
    for req in reqs:
        name = canonicalize_name(req.name)
        if name == "torch":  # the Makefile installs the CPU wheel or keeps the user's build
            assert name not in pins
            continue
        assert name in pins, f"{req}: not in requirements.lock (run `make lock`)"
        assert req.specifier.contains(pins[name], prereleases=True), (
            f"requirements.lock pins {name}=={pins[name]}, outside pyproject's {req} "
            "(run `make lock`)"
        )


def test_make_install_uses_the_lock():
    make = (ROOT / "Makefile").read_text()
    assert "-c $(LOCK)" in make and "LOCK := requirements.lock" in make
