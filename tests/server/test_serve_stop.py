"""`botlab serve` as an operator runs it in a terminal: Ctrl-C (SIGINT) stops it with exit code 0
and no traceback, and the access log keeps commands and refusals but not the polling reads."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import urllib.error
import urllib.request
from pathlib import Path

from server_helpers import free_port, wait_for

from botlab.cli import command
from server.cli_serve import QuietPolling

TOKEN = "serve-stop-test-token-0123456789"
HTTP_TIMEOUT_S = 15.0
"""A request's timeout: an answer may take seconds on a loaded machine (another test worker, a
CPU hog beside it); what is tested is the answer and the log, not its speed."""


def test_ctrl_c_stops_the_server_quietly_and_polling_is_not_logged(
    tmp_path: Path, lcm_url: str
) -> None:
    port = free_port()
    argv = command(
        "serve", "--no-nodes", "--no-viser", "--port", str(port), "--lcm-url", lcm_url,
        "--data-dir", str(tmp_path / "data"),
    )  # fmt: skip
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "BOTLAB_TOKEN": TOKEN}
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, start_new_session=True
    )
    try:
        base = f"http://127.0.0.1:{port}"

        def up() -> bool:
            try:
                return bool(urllib.request.urlopen(f"{base}/api/state", timeout=2).status == 200)
            except OSError:
                return proc.poll() is not None  # not up yet (or exited: the asserts say why)

        wait_for(up, timeout_s=60.0)
        for _ in range(5):  # what a dashboard's polling does
            urllib.request.urlopen(f"{base}/api/state", timeout=HTTP_TIMEOUT_S).read()
        stop = urllib.request.Request(f"{base}/api/stop", data=b"{}", method="POST")
        stop.add_header("Content-Type", "application/json")
        urllib.request.urlopen(stop, timeout=HTTP_TIMEOUT_S).read()
        try:
            urllib.request.urlopen(f"{base}/api/missions/nobody", timeout=HTTP_TIMEOUT_S)
        except urllib.error.HTTPError as err:
            assert err.code == 404
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the terminal's process group
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = out.decode(errors="replace")
    assert proc.returncode == 0, text
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text
    assert "stopped (Ctrl-C)" in text
    assert '"GET /api/state' not in text  # the polling reads ...
    assert '"POST /api/stop HTTP/1.1" 200' in text  # ... but not the commands
    assert '"GET /api/missions/nobody HTTP/1.1" 404' in text  # ... nor the refusals


def access_record(method: str, status: int) -> logging.LogRecord:
    args = ("127.0.0.1:5000", method, "/api/state", "1.1", status)
    return logging.LogRecord(
        "uvicorn.access", logging.INFO, "", 0, '%s - "%s %s HTTP/%s" %d', args, None
    )


def test_polling_reads_are_logged_at_debug_level_only() -> None:
    quiet, root = QuietPolling(), logging.getLogger()
    level = root.level
    try:
        root.setLevel(logging.INFO)
        assert not quiet.filter(access_record("GET", 200))
        assert not quiet.filter(access_record("HEAD", 304))
        assert quiet.filter(access_record("GET", 404)) and quiet.filter(access_record("GET", 500))
        assert quiet.filter(access_record("POST", 200)) and quiet.filter(
            access_record("DELETE", 204)
        )
        root.setLevel(logging.DEBUG)
        assert quiet.filter(access_record("GET", 200))
    finally:
        root.setLevel(level)
