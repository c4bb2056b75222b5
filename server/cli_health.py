"""`botlab health`: exit 0 if the ground station answers `GET /api/state`, else 1 (and why).

The container health check (docker/compose.yaml, the Dockerfile's HEALTHCHECK) and a probe for
systemd or a script. It reads the same `BOTLAB_*` settings as `botlab serve` (host, port,
token), so it asks the server those settings started; `--url` asks another one.
"""

from __future__ import annotations

import argparse
import json
import sys
import urllib.error
import urllib.request

from server.config import Settings


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--url", default=None, help="the server's base URL (default: from BOTLAB_HOST/PORT)"
    )
    parser.add_argument("--timeout-s", type=float, default=3.0, help="answer within (3 s)")


def state_url(settings: Settings) -> str:
    """`/api/state` of the server `settings` describe (a wildcard bind is asked on loopback)."""
    host = "127.0.0.1" if settings.host in ("0.0.0.0", "") else settings.host
    host = "[::1]" if host == "::" else f"[{host}]" if ":" in host else host
    return f"http://{host}:{settings.port}/api/state"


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
    settings = Settings()
    url = args.url.rstrip("/") + "/api/state" if args.url else state_url(settings)
    problem = check(url, settings.token, args.timeout_s)
    if problem is not None:
        sys.stderr.write(f"botlab health: {problem}\n")
        return 1
    sys.stdout.write(f"botlab health: {url} answers\n")
    return 0
