"""`botlab health`: exit 0 if the ground station answers `GET /api/state`, else 1 (and why).

The container health check (docker/compose.yaml, the Dockerfile's HEALTHCHECK) and a probe for
systemd or a script. It reads the same `BOTLAB_*` settings as `botlab serve` (host, port,
token), so it asks the server those settings started; `--url` asks another one. Where the
environment gives BOTLAB_HOST and BOTLAB_PORT (as compose.yaml does) it reads them without
loading pydantic and `server.core.config`: a check then costs about 0.05 s of CPU instead of 0.3,
which matters when an engine runs it every 30 s beside an idle stack.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import urllib.error
import urllib.request
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from server.core.config import Settings


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--url", default=None, help="the server's base URL (default: from BOTLAB_HOST/PORT)"
    )
    parser.add_argument("--timeout-s", type=float, default=3.0, help="answer within (3 s)")


def state_url(host: str, port: int) -> str:
    """`/api/state` of a server bound to `host`:`port` (a wildcard bind is asked on loopback)."""
    host = "127.0.0.1" if host in ("0.0.0.0", "") else host
    host = "[::1]" if host == "::" else f"[{host}]" if ":" in host else host
    return f"http://{host}:{port}/api/state"


def server_address() -> tuple[str, int, str | None]:
    """Host, port and token of the server the `BOTLAB_*` settings describe."""
    env = os.environ
    if "BOTLAB_HOST" in env and env.get("BOTLAB_PORT", "").isdigit():
        return env["BOTLAB_HOST"], int(env["BOTLAB_PORT"]), env.get("BOTLAB_TOKEN") or None
    from server.core.config import Settings  # the defaults, and whatever else the env gives

    settings: Settings = Settings()
    return settings.host, settings.port, settings.token


def check(url: str, token: str | None, timeout_s: float) -> str | None:
    """None if `url` answers 200 with a JSON object within `timeout_s`, else what went wrong."""
    request = urllib.request.Request(url)
    if token:
        request.add_header("Authorization", f"Bearer {token}")
    try:
        with urllib.request.urlopen(request, timeout=timeout_s) as response:
            body = json.loads(response.read())
    except urllib.error.HTTPError as exc:
        return f"{url}: HTTP {exc.code}"
    except (OSError, ValueError) as exc:  # refused, timed out, not JSON
        return f"{url}: {exc}"
    return None if isinstance(body, dict) else f"{url}: not a state object"


def run(args: argparse.Namespace) -> int:
    host, port, token = server_address()
    url = args.url.rstrip("/") + "/api/state" if args.url else state_url(host, port)
    problem = check(url, token, args.timeout_s)
    if problem is not None:
        sys.stderr.write(f"botlab health: {problem}\n")
        return 1
    sys.stdout.write(f"botlab health: {url} answers\n")
    return 0
