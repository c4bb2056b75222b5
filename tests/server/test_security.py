"""Access control as an attacker tries it: foreign Host, foreign Origin, forms, no token.

Each attack of issue 10 is a test here: a page on another site must neither drive the robot
(REST or websocket) nor read its map; a DNS-rebound Host is refused; a form cannot POST control
routes even with the cookie; without the token nothing moves, with it everything does.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from server_helpers import (
    TEST_TOKEN,
    Recorder,
    anonymous_client,
    free_port,
    receive_errors,
    wait_for,
)
from starlette.testclient import WebSocketDenialResponse
from websockets.sync.client import connect as ws_connect

from botlab.codec import channel_codec
from server.app import create_app, dashboard_url, with_token
from server.core.config import Settings
from server.core.security import AccessPolicy, cookie_name, judge

EVIL = "http://evil.example"
CONTROL_POSTS = [
    ("/api/goal", {"x": 0.5, "y": 0.5}),
    ("/api/velocity", {"vx": 0.2, "wz": 0.0}),
    ("/api/motion", {"forward_m": 0.5}),
    ("/api/pose", {"x": 0.0, "y": 0.0, "theta": 0.0}),
    ("/api/missions", {"waypoints": [{"x": 0.5, "y": 0.5}]}),
    ("/api/calibration", {"c_left": 1.0}),
    (
        "/api/pid",
        {
            side: dict.fromkeys(("kp", "ki", "kd", "trim", "integral_limit"), 0.1)
            for side in ("left", "right")
        },
    ),
]


COMMAND_CHANNELS = (
    "MBOT_VEL_CMD",
    "PATH_REQUEST",
    "MOTION_CMD",
    "MBOT_ODOMETRY_RESET",
    "MBOT_SYSTEM_RESET",
    "PID_GAINS_SET",
    "ODOMETRY_CONFIG",
)


@pytest.fixture
def commands(recorder: Recorder) -> Recorder:
    """The recorder, listening to every channel the server commands the bot on."""
    for channel in COMMAND_CHANNELS:
        recorder.listen(channel, channel_codec(channel))
    time.sleep(0.2)  # the subscriptions are in place before the test publishes
    return recorder


def nothing_on(recorder: Recorder, *channels: str, wait_s: float = 0.5) -> bool:
    time.sleep(wait_s)  # what was published has arrived by now (loopback, ttl=0)
    return all(not recorder.got[c] for c in channels)


def test_a_foreign_host_is_refused_everywhere(client: TestClient) -> None:
    for path in ("/api/state", "/", "/docs", "/openapi.json"):
        response = client.get(path, headers={"Host": "evil.example:8000"})
        assert response.status_code == 403, path
        assert "Host" in response.json()["detail"]
    host = {"Host": "evil.example:8000"}
    with (
        pytest.raises(WebSocketDenialResponse) as denied,
        client.websocket_connect("/ws", headers=host),
    ):
        pass
    assert denied.value.status_code == 403
    assert client.get("/api/state", headers={"Host": "localhost:8000"}).status_code == 200


def test_a_foreign_origin_neither_drives_nor_reads(client: TestClient, commands: Recorder) -> None:
    origin = {"Origin": EVIL}
    with (
        pytest.raises(WebSocketDenialResponse) as denied,
        client.websocket_connect("/ws", headers=origin),
    ):
        pass
    assert denied.value.status_code == 403
    for path, body in CONTROL_POSTS:
        assert client.post(path, json=body, headers={"Origin": EVIL}).status_code == 403, path
    assert client.get("/api/map", headers={"Origin": EVIL}).status_code == 403
    assert client.post("/api/nodes/slam/restart", headers={"Origin": EVIL}).status_code == 403
    assert nothing_on(commands, "MBOT_VEL_CMD", "PATH_REQUEST", "MOTION_CMD", "MBOT_ODOMETRY_RESET")
    # the server's own origin is fine
    own = client.get("/api/state", headers={"Origin": "http://127.0.0.1:8000"})
    assert own.status_code == 200


def test_without_the_token_reads_work_and_nothing_moves(
    settings: Settings, commands: Recorder
) -> None:
    with anonymous_client(create_app(settings)) as anon:
        assert anon.get("/api/state").status_code == 200
        assert anon.get("/api/missions").status_code == 200
        for path, body in CONTROL_POSTS:
            refused = anon.post(path, json=body)
            assert refused.status_code == 401, path
            assert refused.headers["www-authenticate"] == "Bearer"
        assert anon.delete("/api/goal").status_code == 401
        wrong = anon.post("/api/velocity", json={"vx": 0.1}, headers={"Authorization": "Bearer x"})
        assert wrong.status_code == 401 and wrong.json()["detail"] == "wrong token"
        assert nothing_on(commands, "MBOT_VEL_CMD", "PATH_REQUEST", "MOTION_CMD")
        # STOP stays open (it can only stop the robot)
        assert anon.post("/api/stop", json={}).status_code == 200
        assert all(v.vx == 0.0 for v in commands.wait("MBOT_VEL_CMD"))


def test_the_websocket_streams_to_anyone_local_but_takes_control_only_with_the_token(
    settings: Settings, commands: Recorder
) -> None:
    with anonymous_client(create_app(settings)) as anon:
        with anon.websocket_connect("/ws") as ws:
            assert ws.receive_json()["type"] == "hello"
            ws.send_text(json.dumps({"type": "velocity", "vx": 0.2}))
            ws.send_text(json.dumps({"type": "set_pose", "x": 1.0, "y": 1.0, "theta": 0.0}))
            errors = receive_errors(ws, 2)
            assert len(errors) == 2 and all("not authorized" in e["message"] for e in errors)
            ws.send_text(json.dumps({"type": "ping", "id": 7}))
            wait_for(lambda: ws.receive_json()["type"] == "pong")
        assert nothing_on(commands, "MBOT_VEL_CMD", "MBOT_ODOMETRY_RESET")
        with anon.websocket_connect(f"/ws?token={TEST_TOKEN}") as ws:
            ws.send_text(json.dumps({"type": "velocity", "vx": 0.2}))
            (vel,) = commands.wait("MBOT_VEL_CMD")
            assert vel.vx == pytest.approx(0.2)


def test_a_form_cannot_post_control_routes_even_with_the_cookie(
    settings: Settings, commands: Recorder
) -> None:
    with anonymous_client(create_app(settings)) as browser:
        browser.cookies.set(cookie_name(settings.port), TEST_TOKEN)
        form = {"content-type": "application/x-www-form-urlencoded"}
        for path in ("/api/nodes/slam/restart", "/api/nodes/bot/stop", "/api/stop", "/api/goal"):
            refused = browser.post(path, content=b"x=1", headers=form)
            assert refused.status_code == 415, path
        plain = browser.post(
            "/api/velocity", content=b'{"vx": 0.2}', headers={"content-type": "text/plain"}
        )
        assert plain.status_code == 415
        assert nothing_on(commands, "MBOT_VEL_CMD", "PATH_REQUEST")
        # the dashboard's own fetch (JSON, the cookie) works
        assert browser.post("/api/velocity", json={"vx": 0.2}).status_code == 202
        assert (
            browser.post("/api/nodes/nope/restart", headers={"x-botlab-request": "1"}).status_code
            == 404
        )


def test_the_printed_url_sets_the_cookie_and_drops_the_token_from_the_address(
    settings: Settings,
) -> None:
    assert dashboard_url(settings) == f"http://127.0.0.1:8000/?token={TEST_TOKEN}"
    with anonymous_client(create_app(settings), follow_redirects=False) as browser:
        first = browser.get(f"/?token={TEST_TOKEN}&panel=map")
        assert first.status_code == 302 and first.headers["location"] == "/?panel=map"
        cookie = first.headers["set-cookie"]
        assert cookie.startswith(f"{cookie_name(8000)}={TEST_TOKEN};")
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
        assert browser.get("/?token=wrong").status_code == 401


def test_off_loopback_reads_need_the_token_too() -> None:
    policy = AccessPolicy.build(
        token="s3cret-token", bind_host="0.0.0.0", port=8000, allowed_hosts=["mbot.local"]
    )
    headers = {"host": "mbot.local:8000"}
    refused = judge(
        policy, kind="http", method="GET", path="/api/state", headers=headers, query_string=""
    )
    assert refused.status == 401
    allowed = judge(
        policy,
        kind="http",
        method="GET",
        path="/api/state",
        headers={**headers, "authorization": "Bearer s3cret-token"},
        query_string="",
    )
    assert allowed.status == 0 and allowed.authorized
    ws = judge(
        policy,
        kind="websocket",
        method="GET",
        path="/ws",
        headers=headers,
        query_string="token=s3cret-token",
    )
    assert ws.status == 0 and ws.authorized
    other = judge(
        policy,
        kind="http",
        method="GET",
        path="/",
        headers={"host": "evil.example"},
        query_string="token=s3cret-token",
    )
    assert other.status == 403


def test_botlab_token_fixes_the_token_and_auth_off_needs_loopback(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("BOTLAB_TOKEN", "fixed-token-123")
    assert with_token(Settings()).token == "fixed-token-123"
    monkeypatch.delenv("BOTLAB_TOKEN")
    first, second = with_token(Settings()).token, with_token(Settings()).token
    assert first and second and first != second and len(first) >= 32
    assert with_token(Settings(auth=False)).token is None


def test_with_auth_off_control_needs_no_token_but_forms_stay_refused(
    settings: Settings, commands: Recorder
) -> None:
    open_settings = settings.model_copy(update={"auth": False, "token": None})
    with anonymous_client(create_app(open_settings)) as anon:
        assert anon.post("/api/velocity", json={"vx": 0.1}).status_code == 202
        form = {"content-type": "application/x-www-form-urlencoded"}
        assert anon.post("/api/stop", content=b"", headers=form).status_code == 415
        assert anon.get("/api/state", headers={"Origin": EVIL}).status_code == 403
        commands.wait("MBOT_VEL_CMD")


def test_the_openapi_declares_the_token(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    assert spec["components"]["securitySchemes"]["token"] == {
        "type": "http",
        "scheme": "bearer",
        "description": spec["components"]["securitySchemes"]["token"]["description"],
    }
    post_goal = spec["paths"]["/api/goal"]["post"]
    assert post_goal["security"] == [{"token": []}]
    assert {"401", "403", "415", "422"} <= set(post_goal["responses"])
    assert "security" not in spec["paths"]["/api/stop"]["post"]


OPEN_ROUTES = {("POST", "/api/stop")}
"""Routes that change something but need no token (STOP can only stop the robot)."""


def test_every_route_that_changes_something_needs_the_token(settings: Settings) -> None:
    """A new POST / PUT / PATCH / DELETE route without `dependencies=CONTROL` fails here, so
    no feature (recordings, replay, alerts, workbench, ...) is left open by forgetting it."""
    from fastapi.routing import APIRoute

    from server.core.security import require_control

    app = create_app(settings)
    unguarded = []
    for route in app.routes:
        if not isinstance(route, APIRoute):
            continue
        for method in route.methods - {"GET", "HEAD", "OPTIONS"}:
            calls = {dep.call for dep in route.dependant.dependencies}
            if require_control not in calls and (method, route.path) not in OPEN_ROUTES:
                unguarded.append(f"{method} {route.path}")
    assert unguarded == []


# -- issue 19.8: the cookie ------------------------------------------------------------------


def cookie_client(settings: Settings, cookie: str) -> TestClient:
    return anonymous_client(create_app(settings), headers={"Cookie": cookie})


def test_a_stale_cookie_is_cleared_reads_go_on_and_the_page_says_the_token_changed(
    settings: Settings,
) -> None:
    """A cookie from before a restart got 401 everywhere, `/` and `POST /api/stop` included."""
    name = cookie_name(settings.port)
    with cookie_client(settings, f"{name}=token-of-an-earlier-run") as client:
        page = client.get("/")
        assert page.status_code == 401 and "token changed" in page.text.lower()
        assert "?token=" in page.text and page.headers["content-type"].startswith("text/html")
        assert (
            f"{name}=;" in page.headers["set-cookie"] and "Max-Age=0" in page.headers["set-cookie"]
        )
        assert client.get("/api/state").status_code == 200  # loopback reads need no token
        stop = client.post("/api/stop", json={"type": "stop"})
        assert stop.status_code == 200, stop.text
        goal = client.post("/api/goal", json={"x": 0.1, "y": 0.1})
        assert goal.status_code == 401  # control still needs the (new) token


def test_another_apps_malformed_cookie_does_not_drop_the_token(settings: Settings) -> None:
    name = cookie_name(settings.port)
    for cookie in (
        f'a="x; {name}={TEST_TOKEN}',
        f'{name}={TEST_TOKEN}; a="x',
        f"x; {name}={TEST_TOKEN}",
    ):
        with cookie_client(settings, cookie) as client:
            answer = client.post("/api/goal", json={"x": 0.1, "y": 0.1})
            assert answer.status_code != 401, (cookie, answer.text)


@pytest.mark.parametrize(
    "headers", [{"Authorization": "Bearer wrong"}, {}], ids=["wrong token", "no token"]
)
def test_stop_is_never_refused_for_its_token_or_its_body(
    settings: Settings, headers: dict[str, str]
) -> None:
    big = b"{" + b" " * (2 * 1024 * 1024) + b"}"  # 2 MB: beyond max_body_bytes
    with anonymous_client(create_app(settings), headers=headers) as client:
        answer = client.post("/api/stop", content=big, headers={"content-type": "application/json"})
        assert answer.status_code == 200, answer.text
        assert client.post(
            "/api/goal", content=big, headers={"content-type": "application/json"}
        ).status_code in (401, 413)


@pytest.mark.slow
def test_the_token_never_reaches_the_access_log(tmp_path: Path, lcm_url: str) -> None:
    """Issue 19.9: uvicorn logged `"WebSocket /ws?token=…" [accepted]`."""
    port = free_port()
    serve = [sys.executable, "-m", "botlab.cli", "--log-level", "info", "serve"]
    serve += ["--port", str(port), "--no-viser", "--no-nodes", "--lcm-url", lcm_url]
    serve += ["--data-dir", str(tmp_path / "data")]
    env = {**os.environ, "BOTLAB_TOKEN": TEST_TOKEN}
    log_path = tmp_path / "serve.log"
    with log_path.open("wb") as log_file:
        proc = subprocess.Popen(
            serve, env=env, stdout=log_file, stderr=subprocess.STDOUT, start_new_session=True
        )
        try:
            base = f"127.0.0.1:{port}"
            wait_for(lambda: _reachable(f"http://{base}/api/state"), 40.0)
            with ws_connect(f"ws://{base}/ws?token={TEST_TOKEN}", open_timeout=10) as ws:
                ws.recv(timeout=15)
            stop = urllib.request.Request(
                f"http://{base}/api/stop?token={TEST_TOKEN}",
                data=b"{}",
                headers={"content-type": "application/json"},
            )
            urllib.request.urlopen(stop, timeout=15).read()
            # the access log has the request (on a loaded machine it may take a moment)
            wait_for(lambda: "POST /api/stop" in log_path.read_text(errors="replace"), 20.0)
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(20)
    text = log_path.read_text(errors="replace")
    assert "WebSocket /ws?token=[secret]" in text, text[-2000:]
    assert "POST /api/stop?token=[secret]" in text, text[-2000:]
    # the only lines that carry it are the URLs printed at start, on purpose
    carrying = [line for line in text.splitlines() if TEST_TOKEN in line]
    printed = ("dashboard: http", "ground station on http")
    assert carrying and all(any(p in line for p in printed) for line in carrying), carrying


def _reachable(url: str) -> bool:
    try:
        urllib.request.urlopen(url, timeout=2).read()
    except OSError:
        return False
    return True
