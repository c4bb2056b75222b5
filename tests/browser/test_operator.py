"""The operator's dashboard in real headless Chromium: alerts and logs, a pose estimate that
pauses guidance, the layout at 1280 x 720 and on a 390 x 844 phone (element boxes, not only
screenshots), themes, the shortcut overlay, the kept layout, the PID charts' window and hold,
and /docs with the network blocked.

One fake bot and server for the module (with the explorer as a supervised node to kill), the
world map standing in for SLAM's; screenshots go to artifacts/.
"""

from __future__ import annotations

import math
import os
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from gs_stack import (
    REPO,
    SOON_MS,
    SOON_S,
    Stack,
    closing_contexts,
    ground_station,
    open_dashboard,
    shared_browser,
    wait_for,
)

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CLIPPED = (Path(__file__).parent / "clipped.js").read_text()
"""JS: what leaves the viewport sideways, and buttons or badges whose text is cut."""
BOX = """(sel) => {
  const r = document.querySelector(sel).getBoundingClientRect();
  return {x: r.x, y: r.y, w: r.width, h: r.height, right: r.right, bottom: r.bottom};
}"""


@pytest.fixture(scope="module")
def stack(module_lcm_url: str) -> Iterator[Stack]:
    logs = REPO / "artifacts" / "browser-operator"
    logs.mkdir(parents=True, exist_ok=True)
    with ground_station(module_lcm_url, logs, viser=False, nodes="explorer") as s:
        yield s


@pytest.fixture(scope="module")
def chromium(stack: Stack) -> Iterator[Any]:
    with shared_browser() as c:
        yield c


@pytest.fixture
def browser(chromium: Any) -> Iterator[Any]:
    """The module's chromium; what the test opened in it is closed after it."""
    with closing_contexts(chromium) as b:
        yield b


@pytest.fixture
def page(browser: Any, stack: Stack) -> Iterator[Any]:
    pg = open_dashboard(browser, stack, 1440, 900)
    yield pg
    assert pg.errors == [], f"page errors: {pg.errors}"


def test_a_killed_node_raises_an_alert_that_stays_until_acknowledged(
    stack: Stack, page: Any, artifacts_dir: Path
) -> None:
    row = page.locator("#nodes-body tr[data-node=explorer]")
    row.locator(".badge.running").wait_for(timeout=20000)
    pid = wait_for(lambda: stack.api("/api/nodes/explorer")["pid"], 10.0, "the node's pid")
    os.kill(pid, signal.SIGKILL)
    alert = page.locator("#alerts-list li[data-key='node:explorer']")
    alert.wait_for(timeout=10000)
    assert "error" in (alert.get_attribute("class") or "")
    assert "node explorer crashed (killed by SIGKILL)" in alert.inner_text()
    # the status bar shows it, and it stays there after the supervisor has restarted the node
    chip = page.locator("#alert-chip")
    chip.wait_for(state="visible")
    assert "node explorer crashed" in chip.inner_text()
    page.locator("#nodes-body tr[data-node=explorer] .badge.running").wait_for(timeout=20000)
    page.wait_for_function(
        "!document.querySelector(\"#alerts-list li[data-key='node:explorer']\")"
        ".classList.contains('active')",
        timeout=10000,
    )
    page.wait_for_timeout(1500)
    assert chip.is_visible() and "running again" in page.locator("#alerts-list").inner_text()
    # the detail: the exit and the node's last lines
    alert.click()
    detail = page.locator("#alerts-list li[data-key='node:explorer'] .alert-detail")
    assert "[supervisor] exited with code -9" in detail.inner_text()
    page.screenshot(path=str(artifacts_dir / "operator-alert-crash.png"))
    # its log, from the alert or the node's row: the supervisor's lines and the node's own
    page.click("#alerts-list li[data-key='node:explorer'] .alert-links button")
    page.locator("#logs").wait_for(state="visible")
    page.wait_for_function(
        "document.getElementById('logs-text').textContent.includes('[supervisor] started pid')"
    )
    assert "explorer node on" in page.locator("#logs-text").inner_text()
    page.screenshot(path=str(artifacts_dir / "operator-node-log.png"))
    page.keyboard.press("Escape")
    page.locator("#logs").wait_for(state="hidden")
    # acknowledged from the status bar: gone from it, marked in the panel and for scripts
    page.click("#alert-chip-ack")
    chip.wait_for(state="hidden", timeout=SOON_MS)
    acked = {a["key"]: a for a in stack.api("/api/alerts")}["node:explorer"]
    assert acked["acknowledged"] is True and acked["count"] == 1
    assert "unacked" not in (alert.get_attribute("class") or "")
    # a second crash asks again
    os.kill(wait_for(lambda: stack.api("/api/nodes/explorer")["pid"], 20.0, "pid"), signal.SIGKILL)
    page.wait_for_function(
        "document.querySelector(\"#alerts-list li[data-key='node:explorer'] .alert-count\")"
        "?.textContent === '×2'",
        timeout=10000,
    )
    chip.wait_for(state="visible")
    page.keyboard.press("k")  # the shortcut acknowledges it
    chip.wait_for(state="hidden", timeout=SOON_MS)
    page.locator("#nodes-body tr[data-node=explorer] .badge.running").wait_for(timeout=20000)


def test_node_buttons_stop_and_start_a_supervised_node(stack: Stack, page: Any) -> None:
    row = page.locator("#nodes-body tr[data-node=explorer]")
    row.locator(".badge.running").wait_for(timeout=20000)
    row.locator("button[data-action=stop]").click()  # no mission runs: nothing to ask
    page.locator("#nodes-body tr[data-node=explorer] .badge.stopped").wait_for(timeout=10000)
    assert stack.api("/api/nodes/explorer")["state"] == "stopped"
    page.locator("#nodes-body tr[data-node=explorer] button[data-action=start]").click()
    page.locator("#nodes-body tr[data-node=explorer] .badge.running").wait_for(timeout=20000)


def test_set_pose_pauses_guidance_until_resumed(
    stack: Stack, page: Any, artifacts_dir: Path
) -> None:
    from botlab.bus import Bus
    from botlab.channels import CONTROLLER_PATH, PATH_REQUEST, TRUE_POSE
    from lcmtypes import path2D_t, planner_request_t, pose2D_t

    requests: list[Any] = []
    paths: list[Any] = []
    truth: list[Any] = []
    bus = Bus(stack.lcm_url)
    bus.subscribe(PATH_REQUEST, planner_request_t, requests.append)
    bus.subscribe(CONTROLLER_PATH, path2D_t, paths.append)
    bus.subscribe(TRUE_POSE, pose2D_t, truth.append)
    bus.start()
    try:
        stack.api("/api/goal", "DELETE")
        pose = stack.api("/api/state")["pose"]
        mission = stack.api(
            "/api/missions", "POST", {"waypoints": [{"x": pose["x"] + 0.3, "y": pose["y"]}]}
        )
        wait_for(lambda: requests, SOON_S, "the mission's PATH_REQUEST")
        page.click("#mode-pose")
        sx, sy = page.evaluate(f"botlab.mapView.toScreen({pose['x']}, {pose['y']})")
        box = page.locator("#map").bounding_box()
        page.mouse.move(box["x"] + sx, box["y"] + sy)
        page.mouse.down()
        page.mouse.move(box["x"] + sx + 60, box["y"] + sy, steps=5)
        page.mouse.up()
        # guidance holds: the path cancelled, the mission paused, Resume offered
        wait_for(lambda: paths and paths[-1].path_length == 0, SOON_S, "an empty CONTROLLER_PATH")
        page.locator("#btn-resume").wait_for(state="visible", timeout=SOON_MS)
        assert "paused: the pose estimate was set" in page.locator("#mission").inner_text()
        assert page.locator("#map-paused").is_visible()
        assert stack.api(f"/api/missions/{mission['id']}")["paused"] is True
        assert page.evaluate("botlab.store.traces.odometry.length") <= 2  # old-frame traces gone
        page.screenshot(path=str(artifacts_dir / "operator-paused.png"))
        sent = len(requests)
        page.wait_for_timeout(2500)  # no request re-sent while paused (the retry is 2 s)
        assert len(requests) == sent
        page.click("#btn-resume")
        again = wait_for(lambda: len(requests) > sent and requests[-1], SOON_S, "a new request")
        assert math.isfinite(again.goal.x)
        page.locator("#btn-resume").wait_for(state="hidden", timeout=SOON_MS)
        assert not stack.api(f"/api/missions/{mission['id']}")["paused"]
        stack.api(f"/api/missions/{mission['id']}", "DELETE")
    finally:
        if truth:  # odometry back on the truth for the other tests
            t = truth[-1]
            stack.api(
                "/api/pose", "POST", {"x": t.x, "y": t.y, "theta": t.theta, "relocate_slam": False}
            )
            stack.api("/api/missions/resume", "POST")
        bus.stop()


def test_at_1280x720_map_lidar_status_and_alerts_fit_without_scrolling(
    stack: Stack, browser: Any, artifacts_dir: Path
) -> None:
    pg = open_dashboard(browser, stack, 1280, 720)
    stack.api("/api/alerts/ack", "POST", {})
    pg.wait_for_timeout(1000)
    assert pg.evaluate("document.documentElement.scrollHeight") <= 720
    assert pg.evaluate("document.documentElement.scrollWidth") <= 1280
    for sel in (
        "#panel-map",
        "#panel-lidar",
        "#panel-alerts",
        ".topbar",
        ".statusbar",
        "#map",
        "#polar",
    ):
        b = pg.evaluate(BOX, sel)
        assert b["x"] >= 0 and b["y"] >= 0 and b["right"] <= 1280 and b["bottom"] <= 720, (sel, b)
        assert b["w"] > 50 and b["h"] > 20, (sel, b)
    assert pg.evaluate(BOX, "#map")["h"] >= 400 and pg.evaluate(BOX, "#polar")["h"] >= 200
    assert pg.evaluate(BOX, ".topbar")["h"] <= 50  # one row
    assert pg.evaluate(CLIPPED) == []
    pg.screenshot(path=str(artifacts_dir / "layout-1280x720.png"))
    # the shortcut overlay
    pg.keyboard.press("?")
    pg.locator("#help").wait_for(state="visible")
    assert "STOP" in pg.locator("#help").inner_text()
    pg.screenshot(path=str(artifacts_dir / "layout-shortcuts.png"))
    pg.keyboard.press("Escape")
    pg.locator("#help").wait_for(state="hidden")
    assert pg.errors == []


def test_on_a_390x844_phone_nothing_is_clipped(
    stack: Stack, browser: Any, artifacts_dir: Path
) -> None:
    pg = open_dashboard(
        browser, stack, 390, 844, has_touch=True, is_mobile=True, device_scale_factor=2
    )
    pg.wait_for_timeout(1000)
    assert pg.evaluate(BOX, ".topbar")["h"] <= 90  # was 157 px
    assert pg.evaluate("document.documentElement.scrollWidth") <= 390
    assert pg.evaluate(CLIPPED) == []
    assert "tap" in pg.locator("#map-hint").inner_text()  # touch hints
    # the node row and its buttons fit the width
    pg.locator("#nodes-body tr[data-node=explorer]").scroll_into_view_if_needed()
    for b in pg.locator("#nodes-body tr[data-node=explorer] button").all():
        box = b.bounding_box()
        assert box["x"] >= 0 and box["x"] + box["width"] <= 390, box
    pg.evaluate("window.scrollTo(0, 0)")
    pg.screenshot(path=str(artifacts_dir / "layout-390x844.png"))
    pg.click("#btn-more")  # the folded readouts
    assert pg.locator("#plan").is_visible() and pg.evaluate(CLIPPED) == []
    pg.screenshot(path=str(artifacts_dir / "layout-390x844-more.png"), full_page=True)
    for view in ("workbench", "calibration"):
        pg.click(f".view-tab[data-view={view}]")
        pg.wait_for_timeout(500)
        assert pg.evaluate(CLIPPED) == [], view
    pg.screenshot(path=str(artifacts_dir / "layout-390x844-workbench.png"), full_page=True)
    assert pg.errors == []


def test_themes_follow_the_system_and_a_choice_is_kept(stack: Stack, browser: Any) -> None:
    pg = open_dashboard(browser, stack, 1280, 720, color_scheme="dark")
    background = "getComputedStyle(document.body).backgroundColor"
    pixel = """(() => {
      const c = document.getElementById("map");
      return Array.from(c.getContext("2d").getImageData(3, 3, 1, 1).data.slice(0, 3));
    })()"""
    assert pg.evaluate("document.documentElement.dataset.theme") == "dark"
    dark_bg, dark_map = pg.evaluate(background), pg.evaluate(pixel)
    pg.emulate_media(color_scheme="light")
    pg.wait_for_function("document.documentElement.dataset.theme === 'light'")
    pg.wait_for_timeout(300)
    light_bg, light_map = pg.evaluate(background), pg.evaluate(pixel)
    assert light_bg != dark_bg and sum(light_map) > sum(dark_map) + 300  # the canvas too
    pg.keyboard.press("t")  # system -> light (kept) -> dark -> system
    pg.keyboard.press("t")
    assert pg.evaluate("document.documentElement.dataset.theme") == "dark"
    pg.reload()
    pg.wait_for_function("document.getElementById('conn').dataset.state === 'connected'")
    assert pg.evaluate("document.documentElement.dataset.theme") == "dark"  # kept, over the system
    assert pg.errors == []


def test_the_layout_is_kept_per_browser(stack: Stack, browser: Any) -> None:
    context = browser.new_context(viewport={"width": 1440, "height": 900})
    pg = context.new_page()
    pg.goto(stack.page_url)
    pg.wait_for_function("document.getElementById('conn').dataset.state === 'connected'")
    side = pg.evaluate(BOX, "#side")["w"]
    split = pg.evaluate(BOX, "#splitter")
    pg.mouse.move(split["x"] + 3, split["y"] + 200)
    pg.mouse.down()
    pg.mouse.move(split["x"] - 97, split["y"] + 200, steps=5)
    pg.mouse.up()
    wider = pg.evaluate(BOX, "#side")["w"]
    assert wider == pytest.approx(side + 100, abs=3)
    pg.click("#panel-nodes .collapse")
    assert pg.evaluate(BOX, "#panel-nodes")["h"] < 50
    pg.click(".view-tab[data-view=workbench]")
    pg.reload()
    pg.wait_for_function("document.getElementById('conn').dataset.state === 'connected'")
    assert pg.evaluate("document.body.dataset.view") == "workbench"
    pg.click(".view-tab[data-view=drive]")
    assert pg.evaluate(BOX, "#side")["w"] == pytest.approx(wider, abs=1)
    assert "collapsed" in (pg.locator("#panel-nodes").get_attribute("class") or "")
    pg.keyboard.press("?")
    pg.click("#layout-reset")
    assert pg.evaluate(BOX, "#side")["w"] == pytest.approx(side, abs=1)
    assert "collapsed" not in (pg.locator("#panel-nodes").get_attribute("class") or "")
    context.close()


def test_pid_charts_keep_30_s_and_hold_stops_the_scrolling(stack: Stack, page: Any) -> None:
    page.keyboard.press("2")
    page.wait_for_function("document.body.dataset.view === 'workbench'")
    assert page.locator("#pid-window").input_value() == "30"
    page.wait_for_function("botlab.pid.data.t.length > 100", timeout=10000)
    legend = page.locator("#chart-left [data-legend]").inner_text()
    assert "setpoint (m/s)" in legend and "measured (m/s)" in legend  # without hovering
    assert "ω measured (rad/s)" in page.locator("#chart-body [data-legend]").inner_text()
    page.keyboard.press("h")
    held = page.evaluate("Array.from(botlab.pid.charts[0].data[0]).length")
    samples = page.evaluate("botlab.pid.samples")
    page.wait_for_timeout(1200)
    assert page.evaluate("botlab.pid.samples") > samples  # the data keeps coming ...
    assert page.evaluate("Array.from(botlab.pid.charts[0].data[0]).length") == held  # ... unshown
    page.click("#pid-hold")
    page.wait_for_function(f"botlab.pid.charts[0].data[0].length !== {held}")
    # x runs from -30 s to now
    assert page.evaluate("botlab.pid.charts[0].data[0].at(-1)") == 0


def test_docs_work_with_the_network_blocked(
    stack: Stack, browser: Any, artifacts_dir: Path
) -> None:
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    outside: list[str] = []

    def only_this_server(route: Any) -> None:
        if route.request.url.startswith(stack.base_url):
            route.continue_()
        else:
            outside.append(route.request.url)
            route.abort()

    context.route("**/*", only_this_server)
    pg = context.new_page()
    pg.goto(stack.base_url + "/docs")
    pg.locator(".opblock").first.wait_for(timeout=20000)
    assert pg.locator(".opblock").count() > 20
    assert "BotLab Ground Station" in pg.locator(".title").inner_text()
    pg.screenshot(path=str(artifacts_dir / "docs-offline.png"))
    pg.goto(stack.base_url + "/redoc")
    pg.get_by_text("/api/alerts/ack").first.wait_for(timeout=30000)
    assert outside == []
    context.close()


def test_the_odometry_panel_applies_settings_on_request_and_shows_the_gyro_in_use(
    stack: Stack, page: Any, artifacts_dir: Path
) -> None:
    from botlab.bus import Bus
    from botlab.channels import ODOMETRY_CONFIG
    from lcmtypes import odometry_config_t

    sent: list[Any] = []
    bus = Bus(stack.lcm_url)
    bus.subscribe(ODOMETRY_CONFIG, odometry_config_t, sent.append)
    bus.start()
    before = wait_for(lambda: stack.api("/api/calibration")["status"], 10.0, "ODOMETRY_STATUS")
    try:
        page.keyboard.press("3")
        page.wait_for_function("document.getElementById('odo-c-left').textContent !== '—'")
        # a threshold far below any real disagreement: the gyro wins on every turning update
        page.fill('[name="gyro_threshold_deg"]', "0.001")
        page.check('[name="gyrodometry_enabled"]')
        page.click("#odo-form button[type=submit]")
        page.locator("#dialog").wait_for(state="visible")
        page.click("#dialog-cancel")  # declined: nothing sent
        page.wait_for_timeout(300)
        assert sent == []
        page.click("#odo-form button[type=submit]")
        page.click("#dialog-ok")
        wait_for(lambda: sent, SOON_S, "ODOMETRY_CONFIG")
        assert math.degrees(sent[-1].gyro_threshold_rad) == pytest.approx(0.001, rel=1e-3)
        assert sent[-1].c_left == pytest.approx(before["c_left"], abs=1e-4)  # kept as shown
        page.wait_for_function("document.getElementById('odo-threshold').textContent === '0.001°'")
        for _ in range(10):  # turn on the spot for a second
            stack.api("/api/velocity", "POST", {"vx": 0.0, "wz": 1.5})
            page.wait_for_timeout(100)
        stack.api("/api/stop", "POST")
        page.wait_for_function(
            "/the gyro won [1-9]\\d* times?/.test(document.getElementById('gyro-use').textContent)",
            timeout=10000,
        )
        page.screenshot(path=str(artifacts_dir / "calibration-odometry.png"))
    finally:
        stack.api(
            "/api/calibration",
            "POST",
            {
                "c_left": before["c_left"],
                "c_right": before["c_right"],
                "track_m": before["track_m"],
                "gyrodometry_enabled": before["gyrodometry_enabled"],
                "gyro_threshold_rad": before["gyro_threshold_rad"],
            },
        )
        bus.stop()
