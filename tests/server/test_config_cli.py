"""Settings (validation, environment), the serve / demo option mapping, pure server modules."""

from __future__ import annotations

import argparse
import json
import logging
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from server.cli_demo import configure as configure_demo
from server.cli_demo import demo_settings
from server.cli_serve import check_lcm, settings_from_args
from server.cli_serve import configure as configure_serve
from server.core.config import NodeSpec, Settings


def parse(configure: object, argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    configure(parser)  # type: ignore[operator]
    return parser.parse_args(argv)


def test_defaults_are_loopback_and_the_standard_ports() -> None:
    s = Settings()
    assert (s.host, s.port, s.viser_port) == ("127.0.0.1", 8000, 8080)
    nodes = s.supervised_nodes()
    assert [n.name for n in nodes] == ["slam", "planner+guidance+explorer"]
    assert [n.node_names for n in nodes] == [["slam"], ["planner", "guidance", "explorer"]]


def test_a_joined_name_runs_its_nodes_in_one_process_each_on_the_bus() -> None:
    url = "udpm://239.255.76.67:7668?ttl=0"
    argv = NodeSpec(name="planner+guidance").argv(url)
    assert argv[1:] == [
        *("-m", "botlab.cli", "node"),
        *("planner", "--lcm-url", url, "+", "guidance", "--lcm-url", url),
    ]
    with pytest.raises(ValidationError, match="args apply to one node"):
        NodeSpec(name="planner+guidance", args=["--preset", "seed"])
    for bad in ("planner+", "+guidance", "planner++guidance", "planner + guidance"):
        with pytest.raises(ValidationError):
            NodeSpec(name=bad)
    args = parse(configure_serve, ["--nodes", "slam, planner+guidance,explorer"])
    assert [n.name for n in settings_from_args(args).nodes] == [
        "slam",
        "planner+guidance",
        "explorer",
    ]


def test_environment_overrides(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("BOTLAB_PORT", "8123")
    monkeypatch.setenv("BOTLAB_NODES", json.dumps([{"name": "slam", "args": ["--x"]}]))
    s = Settings()
    assert s.port == 8123 and s.nodes == [NodeSpec(name="slam", args=["--x"])]


def test_bad_values_are_refused_with_the_reason() -> None:
    with pytest.raises(ValidationError, match="lcm_url"):
        Settings(lcm_url="tcp://nowhere")
    with pytest.raises(ValidationError, match="less than or equal to 65535"):
        Settings(port=70000)
    with pytest.raises(ValidationError, match="unique"):
        Settings(nodes=[NodeSpec(name="a"), NodeSpec(name="a")])
    with pytest.raises(ValidationError):
        NodeSpec(name="rm -rf")
    with pytest.raises(ValidationError, match="Extra inputs"):
        Settings(prot=1)  # type: ignore[call-arg]


def test_a_public_host_is_warned_about_and_cannot_turn_auth_off(
    caplog: pytest.LogCaptureFixture,
) -> None:
    with caplog.at_level(logging.WARNING, logger="server.core.config"):
        assert Settings(host="0.0.0.0").host == "0.0.0.0"
    assert "reachable from other machines" in caplog.text
    assert not Settings(host="127.0.0.1", auth=False).auth
    with pytest.raises(ValueError, match="auth cannot be turned off"):
        Settings(host="0.0.0.0", auth=False)


def test_serve_options_override_settings() -> None:
    args = parse(
        configure_serve,
        ["--port", "9001", "--lcm-url", "udpm://239.255.76.67:7000?ttl=0", "--no-viser"],
    )
    s = settings_from_args(args)
    assert s.port == 9001 and s.lcm_url.endswith(":7000?ttl=0") and not s.viser_enabled
    assert s.host == "127.0.0.1"
    assert settings_from_args(parse(configure_serve, ["--no-nodes"])).supervised_nodes() == []
    only = settings_from_args(parse(configure_serve, ["--nodes", "slam, planner"]))
    assert [n.name for n in only.nodes] == ["slam", "planner"]


def test_demo_supervises_the_fake_bot_on_the_same_bus() -> None:
    url = "udpm://239.255.76.67:7001?ttl=0"
    args = parse(
        configure_demo, ["--world", "yard", "--speed", "2", "--lcm-url", url, "--no-nodes"]
    )
    s = demo_settings(args)
    (bot,) = s.supervised_nodes()
    argv = bot.argv(s.lcm_url)
    assert bot.name == "bot" and argv[1:4] == ["-m", "botlab.cli", "sim"]
    assert argv[argv.index("--world") + 1] == "yard" and argv[argv.index("--lcm-url") + 1] == url
    with_nodes = demo_settings(parse(configure_demo, []))
    assert [n.name for n in with_nodes.supervised_nodes()][:2] == ["bot", "slam"]


def test_demo_takes_a_generated_floor_by_relative_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from botlab.cli import main as botlab_main

    monkeypatch.chdir(tmp_path)
    assert (
        botlab_main(["world", "generate", "--seed", "2", "--size", "16x16", "--out", "f.yaml"]) == 0
    )
    s = demo_settings(parse(configure_demo, ["--world", "f.yaml", "--no-nodes"]))
    (bot,) = s.supervised_nodes()
    argv = bot.argv(s.lcm_url)
    assert argv[argv.index("--world") + 1] == str(tmp_path / "f.yaml")


def test_demo_refuses_a_world_that_is_not_there(capsys: pytest.CaptureFixture[str]) -> None:
    from server.cli_demo import run as run_demo

    assert run_demo(parse(configure_demo, ["--world", "no-such-floor.yaml", "--no-nodes"])) == 2
    assert "no world 'no-such-floor.yaml'" in capsys.readouterr().err


def test_the_servers_pure_parts_load_no_lcm_or_web_stack() -> None:
    probe = (
        "import sys, json\n"
        "import server.model.missions, server.feed.outbox, server.wire.protocol\n"
        "import server.station.state, server.model.alerts\n"
        "bad = ('lcm', 'fastapi', 'starlette', 'uvicorn', 'websockets')\n"
        "print(json.dumps([m for m in bad if m in sys.modules]))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == []


def test_an_lcm_url_that_cannot_open_is_explained(lcm_url: str) -> None:
    assert check_lcm(lcm_url) is None
    problem = check_lcm("udpm://10.0.0.1:7667?ttl=0")  # not a multicast group
    assert problem is not None and "multicast" in problem
