"""deploy/botlab.service: systemd accepts it, and it runs `botlab serve` as documented."""

from __future__ import annotations

import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

from botlab.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "deploy" / "botlab.service"
PREFIX = "/opt/botlab"
"""Where docs/server.md installs the checkout on the robot."""


def unit_entries(text: str) -> dict[str, list[tuple[str, str]]]:
    """`{section: [(key, value), ...]}`, keys repeated as systemd allows (Environment=)."""
    sections: dict[str, list[tuple[str, str]]] = {}
    current = None
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("[") and line.endswith("]"):
            current = sections.setdefault(line[1:-1], [])
            continue
        assert current is not None, f"entry outside a section: {line!r}"
        key, sep, value = line.partition("=")
        assert sep, f"not KEY=VALUE: {line!r}"
        current.append((key.strip(), value.strip()))
    return sections


def values(section: list[tuple[str, str]], key: str) -> list[str]:
    return [v for k, v in section if k == key]


def test_systemd_analyze_verify_accepts_the_unit(tmp_path: Path) -> None:
    """systemd's own parser finds no error and no ignored line (it exits 0 on those, so its
    messages are what is checked); the install prefix is pointed at this checkout, whose
    `.venv/bin/botlab` it requires to be there."""
    if shutil.which("systemd-analyze") is None:
        pytest.skip("systemd-analyze is not installed (Debian's systemd package has it)")
    if not (ROOT / ".venv" / "bin" / "botlab").exists():
        pytest.skip("no .venv/bin/botlab in this checkout (make venv)")
    unit = tmp_path / "botlab.service"
    unit.write_text(UNIT.read_text().replace(PREFIX, str(ROOT)))
    out = subprocess.run(
        ["systemd-analyze", "verify", str(unit)], capture_output=True, text=True, timeout=60
    )
    messages = [line for line in (out.stdout + out.stderr).splitlines() if "botlab" in line]
    assert out.returncode == 0 and not messages, out.stdout + out.stderr


def test_the_verify_check_catches_a_bad_unit(tmp_path: Path) -> None:
    """The same check fails on a unit with a misspelt key and a bad value."""
    if shutil.which("systemd-analyze") is None:
        pytest.skip("systemd-analyze is not installed (Debian's systemd package has it)")
    unit = tmp_path / "botlab.service"
    text = UNIT.read_text().replace(PREFIX, str(ROOT))
    unit.write_text(text.replace("KillMode=", "KilMode=").replace("=on-failure", "=sometimes"))
    out = subprocess.run(
        ["systemd-analyze", "verify", str(unit)], capture_output=True, text=True, timeout=60
    )
    messages = out.stdout + out.stderr
    assert "KilMode" in messages and "sometimes" in messages


def test_the_unit_serves_on_loopback_and_restarts_on_failure() -> None:
    service = unit_entries(UNIT.read_text())["Service"]
    assert values(service, "Restart") == ["on-failure"]
    assert values(service, "KillMode") == ["mixed"]  # the server stops its nodes itself
    env = dict(
        item.split("=", 1) for line in values(service, "Environment") for item in shlex.split(line)
    )
    assert env["BOTLAB_HOST"] == "127.0.0.1"
    # configurable: the environment file is read after the defaults, and may be absent
    keys = [k for k, _ in service]
    assert values(service, "EnvironmentFile") == ["-/etc/botlab/botlab.env"]
    assert keys.index("EnvironmentFile") > max(i for i, k in enumerate(keys) if k == "Environment")


def test_the_unit_command_is_botlab_serve_as_the_cli_parses_it() -> None:
    service = unit_entries(UNIT.read_text())["Service"]
    (exec_start,) = values(service, "ExecStart")
    argv = shlex.split(exec_start)
    assert argv[0] == f"{PREFIX}/.venv/bin/botlab"  # the venv `make venv` makes in the checkout
    args = build_parser(argv[1:]).parse_args(argv[1:])
    assert args.command == "serve"
    assert args.host is None  # BOTLAB_HOST from the unit's environment decides
