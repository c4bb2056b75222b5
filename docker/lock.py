"""The image's pinned dependencies, `docker/requirements.lock`, kept in step with pyproject.toml.

    python3 docker/lock.py             # compile the lock again only if pyproject's deps changed
    python3 docker/lock.py --upgrade   # compile it anew: the newest versions that still fit
    python3 docker/lock.py --check     # exit 1 if the lock is stale (a test runs this)
    python3 docker/lock.py --constraints OUT   # the pins without hashes, for `pip install -c`

The lock is pip-tools' `pip-compile --generate-hashes` of pyproject.toml (every runtime
dependency and the build backend, each pinned with the hashes of all its files, so the image
installs with `pip install --require-hashes`). Its first line is a digest of what it was
compiled from (the dependencies, the build requirements and requires-python), so `make`
recompiles it when they change, not when a checkout's file times
say so, and an image built next month installs what was tested. pip-tools runs in a venv of
its own (`artifacts/lock-tools`), so a stale lock never has to be installed to be renewed.
It compiles only with the Python the image has (3.11): pip-compile resolves for the
interpreter it runs on.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "docker" / "requirements.lock"
TOOLS = ROOT / "artifacts" / "lock-tools"
PIP_TOOLS = "pip-tools>=7.4"
IMAGE_PYTHON = (3, 11)
DIGEST_PREFIX = "# compiled from pyproject.toml sha256:"


def inputs_digest(pyproject: Path = ROOT / "pyproject.toml") -> str:
    """Digest of what the lock depends on in `pyproject`."""
    data = tomllib.loads(pyproject.read_text())
    inputs = {
        "dependencies": data["project"].get("dependencies", []),
        "requires-python": data["project"].get("requires-python", ""),
        "build-system": data.get("build-system", {}).get("requires", []),
    }
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


def lock_digest(lock: Path = LOCK) -> str | None:
    """The digest the lock was compiled from (None: no lock, or no digest line)."""
    if not lock.exists():
        return None
    first = lock.read_text().split("\n", 1)[0]
    return first.removeprefix(DIGEST_PREFIX) if first.startswith(DIGEST_PREFIX) else None


def is_current(lock: Path = LOCK, pyproject: Path = ROOT / "pyproject.toml") -> bool:
    return lock_digest(lock) == inputs_digest(pyproject)


def pins(lock: Path = LOCK) -> dict[str, str]:
    """`{name: version}` of every requirement the lock pins (names as written there)."""
    found = {}
    for line in lock.read_text().splitlines():
        if line and not line[0].isspace() and not line.startswith(("#", "-")) and "==" in line:
            name, version = line.split("==", 1)
            found[name.strip()] = version.split()[0].rstrip("\\").strip()
    return found


def pip_compile(upgrade: bool) -> None:
    if sys.version_info[:2] != IMAGE_PYTHON:
        raise SystemExit(
            "docker/lock.py compiles the lock for the image's Python "
            f"{'.'.join(map(str, IMAGE_PYTHON))}: run it with that (PYTHON=python3.11 make lock)"
        )
    python = TOOLS / "bin" / "python"
    if not (TOOLS / "bin" / "pip-compile").exists():
        subprocess.run([sys.executable, "-m", "venv", str(TOOLS)], check=True)
        pip = [str(python), "-m", "pip", "install", "--quiet"]
        subprocess.run([*pip, PIP_TOOLS], check=True)
    out = LOCK.with_suffix(".tmp")
    cmd = [str(TOOLS / "bin" / "pip-compile"), "--quiet", "--generate-hashes", "--allow-unsafe"]
    cmd += ["--strip-extras", "--all-build-deps", "--no-emit-find-links", "--no-emit-index-url"]
    cmd += ["--no-emit-trusted-host", "--output-file", str(out.relative_to(ROOT))]
    if upgrade:
        cmd.append("--upgrade")
    elif LOCK.exists():
        out.write_text(LOCK.read_text())  # pip-compile keeps the pins that still fit
    env = {**os.environ, "CUSTOM_COMPILE_COMMAND": "make lock"}
    subprocess.run([*cmd, "pyproject.toml"], cwd=ROOT, env=env, check=True)
    body = out.read_text()
    out.write_text(f"{DIGEST_PREFIX}{inputs_digest()}\n{body}")
    out.replace(LOCK)


def constraints(out: Path) -> None:
    """The lock's pins as a constraints file without hashes (`pip install -c OUT`)."""
    lines = [f"{name}=={version}" for name, version in sorted(pins().items())]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("# generated from docker/requirements.lock by docker/lock.py\n")
    with out.open("a") as f:
        f.write("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--upgrade", action="store_true", help="compile anew, newest versions")
    parser.add_argument("--check", action="store_true", help="exit 1 if the lock is stale")
    parser.add_argument("--constraints", type=Path, help="write the pins without hashes here")
    args = parser.parse_args(argv)
    if args.check:
        if is_current():
            return 0
        sys.stderr.write(f"{LOCK.relative_to(ROOT)} is stale: run `make lock`\n")
        return 1
    if args.upgrade or not is_current():
        pip_compile(args.upgrade)
        sys.stdout.write(f"compiled {LOCK.relative_to(ROOT)}\n")
    else:
        LOCK.touch()  # current: only its time was older than pyproject.toml's
    if args.constraints:
        constraints(args.constraints)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
