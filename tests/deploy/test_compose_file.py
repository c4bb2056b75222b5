"""docker/compose.yaml: host network, loopback, and MBOT_LCM_URL as the one switch to a real bot.

The services' shell commands are run here as the containers run them (compose's `$$` is a `$`),
with a stand-in `botlab` on the PATH that prints the arguments it was given.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())
FAKE_URL = "udpm://239.255.76.67:7667?ttl=0"
MBOT_URL = "udpm://239.255.76.67:7667?ttl=1"


def default_of(value: str) -> str:
    """The value compose gives `${NAME:-default}` when NAME is not set."""
    return re.sub(r"\$\{\w+:-([^}]*)\}", r"\1", value)


def run_service(tmp_path: Path, service: str, **extra_env: str) -> tuple[int, str]:
    spec: dict[str, Any] = COMPOSE["services"][service]
    argv = [part.replace("$$", "$") for part in spec["command"]]
    fake = tmp_path / "bin" / "botlab"
    fake.parent.mkdir(exist_ok=True)
    fake.write_text('#!/bin/sh\necho "botlab $*"\n')
    fake.chmod(0o755)
    env = {k: default_of(v) for k, v in spec["environment"].items() if v is not None}
    env |= {"PATH": f"{fake.parent}:{os.environ['PATH']}", **extra_env}
    out = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=30)
    return out.returncode, out.stdout


def test_both_services_share_the_hosts_network_and_the_fake_bus() -> None:
    services = COMPOSE["services"]
    for name in ("bot", "server"):
        assert services[name]["network_mode"] == "host"
        assert default_of(services[name]["environment"]["BOTLAB_LCM_URL"]) == FAKE_URL
    assert default_of(services["server"]["environment"]["BOTLAB_HOST"]) == "127.0.0.1"
    assert services["server"]["healthcheck"]["test"] == ["CMD-SHELL", "botlab health"]


def test_by_default_the_fake_bot_runs_and_the_server_listens_to_it(tmp_path: Path) -> None:
    code, out = run_service(tmp_path, "bot")
    assert code == 0
    assert out.split() == f"botlab sim --world maze --speed 1 --seed 0 --lcm-url {FAKE_URL}".split()
    code, out = run_service(tmp_path, "server")
    assert (code, out.split()) == (0, ["botlab", "serve", "--lcm-url", FAKE_URL])


def test_mbot_lcm_url_points_the_server_at_the_mbot_and_keeps_the_fake_bot_off(
    tmp_path: Path,
) -> None:
    code, out = run_service(tmp_path, "bot", MBOT_LCM_URL=MBOT_URL)
    assert code == 0  # restart: on-failure, so it stays stopped
    assert "botlab" not in out.split()[0] and "no fake bot" in out
    assert COMPOSE["services"]["bot"]["restart"] == "on-failure"
    # ... and the server does not wait for it (podman-compose 1.6 waited for ever)
    assert "depends_on" not in COMPOSE["services"]["server"]
    code, out = run_service(tmp_path, "server", MBOT_LCM_URL=MBOT_URL)
    assert (code, out.split()) == (0, ["botlab", "serve", "--lcm-url", MBOT_URL])


@pytest.mark.parametrize("service", ["bot", "server"])
def test_an_empty_mbot_lcm_url_counts_as_unset(tmp_path: Path, service: str) -> None:
    code, out = run_service(tmp_path, service, MBOT_LCM_URL="")
    assert code == 0 and FAKE_URL in out
