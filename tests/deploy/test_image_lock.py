"""docker/requirements.lock: the image's pins, in step with pyproject.toml (docker/lock.py)."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

from docker_scripts import load_script
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[2]


lock = load_script("lock")


def test_the_lock_was_compiled_from_the_current_pyproject() -> None:
    """Fails when pyproject's dependencies change without `make lock` (or `make venv`)."""
    out = subprocess.run(
        [sys.executable, str(ROOT / "docker" / "lock.py"), "--check"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr


def test_every_dependency_is_pinned_to_a_version_it_admits() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    wanted = project["project"]["dependencies"] + project["build-system"]["requires"]
    pins = {canonicalize_name(name): version for name, version in lock.pins().items()}
    for text in wanted:
        requirement = Requirement(text)
        name = canonicalize_name(requirement.name)
        assert name in pins, f"{name} is not in the lock"
        assert requirement.specifier.contains(pins[name], prereleases=True), (text, pins[name])


def test_every_pin_carries_hashes_and_the_image_requires_them() -> None:
    hashes: dict[str, int] = {}
    name = None
    for line in lock.LOCK.read_text().splitlines():
        if line and not line[0].isspace() and "==" in line and not line.startswith("#"):
            name = line.split("==")[0]
            hashes[name] = 0
        elif name is not None and re.match(r"\s+--hash=sha256:[0-9a-f]{64}", line):
            hashes[name] += 1
    assert hashes.keys() == lock.pins().keys() and len(hashes) > 20
    assert all(hashes.values()), [n for n, count in hashes.items() if not count]
    dockerfile = (ROOT / "docker" / "Dockerfile").read_text()
    assert "pip install --require-hashes -r /tmp/requirements.lock" in dockerfile


def test_a_changed_dependency_makes_the_lock_stale(tmp_path: Path) -> None:
    pyproject = tmp_path / "pyproject.toml"
    original = (ROOT / "pyproject.toml").read_text()
    pyproject.write_text(original)
    assert lock.is_current(lock.LOCK, pyproject)
    pyproject.write_text(original.replace('"numpy>=1.26"', '"numpy>=1.27"'))
    assert not lock.is_current(lock.LOCK, pyproject)
    # what is not a dependency (a tool's settings) leaves it current
    pyproject.write_text(original.replace("line-length = 100", "line-length = 99"))
    assert lock.is_current(lock.LOCK, pyproject)
