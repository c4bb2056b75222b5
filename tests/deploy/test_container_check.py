"""The parts of docker/check.py (`make container-check`) that need no container engine."""

from __future__ import annotations

from pathlib import Path

from docker_scripts import load_script

check = load_script("check")


def test_the_stand_in_base_uses_the_mirror_of_the_hosts_apt(tmp_path: Path) -> None:
    (tmp_path / "sources.list.d").mkdir()
    (tmp_path / "sources.list.d" / "debian.sources").write_text(
        "Types: deb\nURIs: http://mirror.example/debian\nSuites: bookworm bookworm-updates\n"
        "Components: main\n\nTypes: deb\nURIs: http://security.example/debian-security\n"
        "Suites: bookworm-security\nComponents: main\n"
    )
    assert check.debian_mirror(tmp_path) == "http://mirror.example/debian"


def test_a_one_line_sources_list_is_read_too(tmp_path: Path) -> None:
    (tmp_path / "sources.list").write_text(
        "# comment\ndeb http://security.example/x bookworm-security main\n"
        "deb http://old.example/debian bookworm main contrib\n"
    )
    assert check.debian_mirror(tmp_path) == "http://old.example/debian"
    assert check.debian_mirror(tmp_path / "nothing") is None  # debootstrap's own default


def test_debians_podman_compose_1_0_3_is_too_old_for_host_networking() -> None:
    debian = (
        "['podman', '--version', '']\nusing podman version: 4.3.1\npodman-composer version  1.0.3\n"
    )
    assert check.compose_version(debian) == (1, 0, 3) < (1, 0, 4)
    assert check.compose_version("podman-compose version 1.6.0\npodman version 4.3.1") >= (1, 0, 4)
    assert check.compose_version("command not found") == (0,)


def test_a_service_container_is_found_under_either_engines_name() -> None:
    class Listing(check.Stack):  # type: ignore[name-defined,misc]
        def containers(self) -> list[str]:
            return ["p_bot_1", "p-server-1", "p_serverless_1"]

    stack = Listing(engine=None, project="p", env={"BOTLAB_PORT": "1"})
    assert stack.container("server") == "p-server-1"  # docker compose's name
    assert stack.container("bot") == "p_bot_1"  # podman-compose's
    assert stack.url == "http://127.0.0.1:1"
