"""`botlab health`: 0 when the ground station answers /api/state, 1 (and why) otherwise."""

from __future__ import annotations

import http.server
import os
import subprocess
import sys
import threading
from collections.abc import Iterator

import pytest
from server_helpers import free_port, uvicorn_in_thread

from botlab.cli import main
from server.core.config import Settings


@pytest.fixture
def server_port(settings: Settings) -> Iterator[int]:
    """The real app on uvicorn, 127.0.0.1 and a free port."""
    with uvicorn_in_thread(settings) as port:
        yield port


def test_healthy_when_the_server_answers(
    server_port: int, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["health", "--url", f"http://127.0.0.1:{server_port}"]) == 0
    assert f"127.0.0.1:{server_port}/api/state answers" in capsys.readouterr().out


def test_asks_the_port_the_settings_give(server_port: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """As in the container: BOTLAB_PORT (and a wildcard BOTLAB_HOST, asked on loopback)."""
    monkeypatch.setenv("BOTLAB_PORT", str(server_port))
    monkeypatch.setenv("BOTLAB_HOST", "0.0.0.0")
    assert main(["health"]) == 0
    monkeypatch.setenv("BOTLAB_PORT", str(free_port()))
    assert main(["health", "--timeout-s", "1"]) == 1


def test_the_defaults_come_from_the_settings(
    server_port: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without BOTLAB_HOST it asks server.core.config's default host (127.0.0.1)."""
    monkeypatch.delenv("BOTLAB_HOST", raising=False)
    monkeypatch.setenv("BOTLAB_PORT", str(server_port))
    assert main(["health"]) == 0


def test_with_host_and_port_in_the_environment_pydantic_is_not_loaded() -> None:
    """What keeps a check every 30 s cheap beside an idle stack."""
    code = (
        "import sys; from botlab.cli import main; main(['health', '--timeout-s', '0.5']);"
        "print(sorted(m for m in sys.modules if m.startswith(('pydantic', 'server.core.config'))))"
    )
    env = {**os.environ, "BOTLAB_HOST": "127.0.0.1", "BOTLAB_PORT": str(free_port())}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
    assert "refused" in out.stderr


def test_unhealthy_when_nothing_listens(capsys: pytest.CaptureFixture[str]) -> None:
    port = free_port()
    assert main(["health", "--url", f"http://127.0.0.1:{port}", "--timeout-s", "1"]) == 1
    assert "refused" in capsys.readouterr().err


class Answer(http.server.BaseHTTPRequestHandler):
    status = 200
    body = b"{}"

    def do_GET(self) -> None:
        self.send_response(self.status)
        self.end_headers()
        self.wfile.write(self.body)

    def log_message(self, *args: object) -> None:
        pass


@pytest.mark.parametrize(
    ("status", "body", "why"),
    [(500, b"{}", "HTTP 500"), (200, b"<html>", "Expecting value"), (200, b"[1]", "not a state")],
)
def test_unhealthy_when_the_answer_is_wrong(
    status: int, body: bytes, why: str, capsys: pytest.CaptureFixture[str]
) -> None:
    handler = type("Wrong", (Answer,), {"status": status, "body": body})
    httpd = http.server.HTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        url = f"http://127.0.0.1:{httpd.server_port}"
        assert main(["health", "--url", url, "--timeout-s", "2"]) == 1
    finally:
        httpd.shutdown()
    assert why in capsys.readouterr().err
