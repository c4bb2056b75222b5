"""The dashboard in real headless Chromium against the real server and the fake bot.

The module starts `botlab sim` and `botlab serve --no-nodes` once, on its own LCM URL and free
ports, and publishes the world map as SLAM_MAP (standing in for the SLAM node); each test opens
`/` in a fresh browser page and drives it as a user would, reading the robot's pose where it
needs one (an earlier test may have moved it). Screenshots go to the artifacts folder.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from gs_stack import (
    REPO,
    SOON_S,
    Stack,
    closing_contexts,
    ground_station,
    open_dashboard,
    shared_browser,
    wait_for,
)

from botlab.types import OccupancyGrid

pytestmark = [pytest.mark.browser, pytest.mark.slow]

# JS: a hash of a canvas' pixels and how many differ from the panel background (#0d1118)
CANVAS_STATS = """(id) => {
  const c = document.getElementById(id);
  const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
  let h = 2166136261, drawn = 0;
  for (let i = 0; i < d.length; i += 4) {
    h = Math.imul(h ^ (d[i] | (d[i + 1] << 8) | (d[i + 2] << 16)), 16777619) >>> 0;
    if (Math.abs(d[i] - 13) + Math.abs(d[i + 1] - 17) + Math.abs(d[i + 2] - 24) > 30) drawn++;
  }
  return {hash: h, drawn: drawn / (d.length / 4)};
}"""


@pytest.fixture(scope="module")
def stack(module_lcm_url: str) -> Iterator[Stack]:
    """One fake bot and server for the module (starting them is most of a test's time)."""
    logs = REPO / "artifacts" / "browser-dashboard"  # the module's own (a worker beside)
    logs.mkdir(parents=True, exist_ok=True)
    with ground_station(module_lcm_url, logs, viser=False) as s:
        yield s


@pytest.fixture(scope="module")
def chromium(stack: Stack) -> Iterator[Any]:
    with shared_browser() as c:
        yield c


@pytest.fixture
def page(stack: Stack, chromium: Any) -> Iterator[Any]:
    """A dashboard page of the test's own (its own browser context) in the module's chromium;
    it must have had no errors."""
    with closing_contexts(chromium) as browser:
        pg = open_dashboard(browser, stack, 1440, 960)
        pg.wait_for_function("botlab.store.scanCount > 2", timeout=20000)
        yield pg
        assert pg.errors == [], f"page errors: {pg.errors}"


def map_point_to_page(page: Any, x: float, y: float) -> tuple[float, float]:
    """Page coordinates (CSS px) of a map-frame point in the map canvas."""
    sx, sy = page.evaluate(f"botlab.mapView.toScreen({x}, {y})")
    box = page.locator("#map").bounding_box()
    return box["x"] + sx, box["y"] + sy


def free_point_near_robot(stack: Stack, distance_m: float = 0.3) -> tuple[float, float]:
    """A free point of the world `distance_m` from the robot, with free cells around it."""
    assert stack.map_publisher is not None
    world = stack.map_publisher.world
    pose = stack.api("/api/state")["pose"]
    for k in range(16):
        a = k * math.tau / 16
        x, y = pose["x"] + distance_m * math.cos(a), pose["y"] + distance_m * math.sin(a)
        around = [(x + dx, y + dy) for dx in (-0.08, 0, 0.08) for dy in (-0.08, 0, 0.08)]
        if not any(world.is_occupied_xy(px, py) for px, py in around):
            return x, y
    raise AssertionError(f"no free point {distance_m} m around {pose}")


def test_dashboard_loads_and_draws_the_live_map_and_scan(
    stack: Stack, page: Any, artifacts_dir: Path
) -> None:
    # the decoded map is the one on the bus: same size, same cells
    assert stack.map_publisher is not None
    grid = stack.map_publisher.grid
    meta = page.evaluate("botlab.frames.map.meta")
    assert (meta["width"], meta["height"]) == (grid.width, grid.height)
    cell_sum = page.evaluate("botlab.frames.map.cells.reduce((a, b) => a + b, 0)")
    assert cell_sum == int(grid.cells.astype(int).sum())

    # a changed block arrives as a partial frame (only the changed rectangle) and is applied
    cells = grid.cells.copy()
    cells[20:30, 40:55] = 99
    stack.map_publisher.grid = OccupancyGrid(
        cells, grid.origin_x_m, grid.origin_y_m, grid.cell_size_m, grid.t + 1.0
    )
    frames_before = page.evaluate("botlab.frames.frames")
    page.wait_for_function(
        f"botlab.frames.map.cells.reduce((a, b) => a + b, 0) === {int(cells.astype(int).sum())}",
        timeout=10000,
    )
    assert page.evaluate("botlab.frames.map.cells[25 * botlab.frames.map.meta.width + 45]") == 99
    assert page.evaluate("botlab.frames.frames") > frames_before

    before = {c: page.evaluate(CANVAS_STATS, c) for c in ("map", "polar")}
    assert before["map"]["drawn"] > 0.2, before  # the maze fills much of the panel
    assert before["polar"]["drawn"] > 0.02, before  # rings plus the returns
    page.wait_for_timeout(1500)
    after = {c: page.evaluate(CANVAS_STATS, c) for c in ("map", "polar")}
    # a new scan (range noise, dropouts) redraws both
    assert after["map"]["hash"] != before["map"]["hash"]
    assert after["polar"]["hash"] != before["polar"]["hash"]

    # the status bar and the readouts are live
    page.wait_for_function("document.querySelector('#rates [data-channel=LIDAR]') !== null")
    lidar = page.locator("#rates [data-channel=LIDAR]").inner_text()
    assert "Hz" in lidar and not lidar.strip().endswith(" 0.0 Hz"), lidar
    assert page.locator("#pose-x").inner_text().endswith(" m")
    assert page.evaluate("botlab.pid.samples") > 0  # wheel telemetry reached the PID plots
    page.screenshot(path=str(artifacts_dir / "dashboard.png"), full_page=True)

    # the C-space overlay tints the inflated walls red
    reddish = """() => {
      const c = document.getElementById("map");
      const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
      let n = 0;
      for (let i = 0; i < d.length; i += 4) if (d[i] > d[i + 1] + 40 && d[i] > d[i + 2] + 20) n++;
      return n;
    }"""
    page.wait_for_function("botlab.frames.cspace.meta !== null", timeout=15000)
    red_before = page.evaluate(reddish)
    page.click("[data-layer=cspace]")
    page.wait_for_timeout(300)
    assert page.evaluate(reddish) > red_before + 2000
    page.click("[data-layer=cspace]")

    # every export link downloads something
    page.click(".menu summary")
    links = page.eval_on_selector_all(".menu-list a", "els => els.map(e => e.href)")
    assert len(links) == 5
    for href in links:
        resp = page.request.get(href)
        assert resp.status == 200 and len(resp.body()) > 0, href


def test_click_on_the_map_sets_a_goal_and_drag_sets_its_heading(
    stack: Stack, page: Any, artifacts_dir: Path
) -> None:
    stack.api("/api/goal", "DELETE")  # an earlier test's goal, if any
    x, y = free_point_near_robot(stack)
    px, py = map_point_to_page(page, x, y)
    page.mouse.click(px, py)
    goal = wait_for(lambda: stack.api("/api/goal")["goal"], SOON_S, "the goal")
    scale = page.evaluate("botlab.mapView.view.scale")  # px per m
    tol_m = 2.0 / scale + 1e-3
    assert goal["x"] == pytest.approx(x, abs=tol_m) and goal["y"] == pytest.approx(y, abs=tol_m)
    page.wait_for_function("botlab.store.goal !== null")

    # drag toward page-up = map +y: heading +90 degrees
    page.mouse.move(px, py)
    page.mouse.down()
    for k in range(1, 6):
        page.mouse.move(px, py - 12 * k)
    page.mouse.up()

    def turned() -> Any:
        g = stack.api("/api/goal")["goal"]
        return g if g and abs(g["theta"] - math.pi / 2) < 0.05 else None

    goal = wait_for(turned, SOON_S, "a goal with heading +90°")
    assert goal["x"] == pytest.approx(x, abs=tol_m)
    page.screenshot(path=str(artifacts_dir / "dashboard-goal.png"))

    # shift-drag pans the view and sets no goal
    view_before = page.evaluate("[botlab.mapView.view.cx, botlab.mapView.view.cy]")
    page.keyboard.down("Shift")
    page.mouse.move(px, py)
    page.mouse.down()
    page.mouse.move(px + 80, py + 30, steps=5)
    page.mouse.up()
    page.keyboard.up("Shift")
    view_after = page.evaluate("[botlab.mapView.view.cx, botlab.mapView.view.cy]")
    assert view_after[0] == pytest.approx(view_before[0] - 80 / scale, abs=1e-6)
    assert stack.api("/api/goal")["goal"]["theta"] == pytest.approx(goal["theta"])


def test_a_key_press_publishes_a_velocity_command_and_release_stops(
    stack: Stack, page: Any
) -> None:
    from botlab.bus import Bus
    from botlab.channels import MBOT_VEL_CMD
    from lcmtypes import twist2D_t

    seen: list[tuple[float, float]] = []
    lock = threading.Lock()

    def on_cmd(msg: Any) -> None:
        with lock:
            seen.append((msg.vx, msg.wz))

    bus = Bus(stack.lcm_url)
    bus.subscribe(MBOT_VEL_CMD, twist2D_t, on_cmd)
    bus.start()
    try:
        speed = float(page.locator("#speed").input_value())
        page.keyboard.down("w")
        wait_for(lambda: any(vx > 0 for vx, _ in seen), SOON_S, "a forward command on MBOT_VEL_CMD")

        def forward() -> list[tuple[float, float]]:
            with lock:
                return [c for c in seen if c[0] > 0]

        # held keys repeat at 10 Hz (the bot's watchdog is 0.5 s): while held, more come
        wait_for(lambda: len(forward()) >= 3, SOON_S, "the held key's repeated commands")
        page.keyboard.up("w")
        wait_for(lambda: seen[-1] == (0.0, 0.0), SOON_S, "a stop on release")
        page.wait_for_timeout(300)  # and no repeat after it
        with lock:
            last = seen[-1]
        assert forward()[0][0] == pytest.approx(speed, rel=1e-3) and forward()[0][1] == 0.0
        assert last == (0.0, 0.0)  # key release stops

        page.keyboard.down("ArrowLeft")
        wait_for(lambda: seen[-1][1] > 0, SOON_S, "a left turn command")
        page.keyboard.press("Space")  # STOP
        page.keyboard.up("ArrowLeft")
        wait_for(lambda: seen[-1] == (0.0, 0.0), SOON_S, "a stop after STOP")
        page.wait_for_timeout(300)  # and no turn after it
        assert seen[-1] == (0.0, 0.0)
    finally:
        bus.stop()


def test_set_pose_mode_drag_publishes_an_odometry_reset(stack: Stack, page: Any) -> None:
    from botlab.bus import Bus
    from botlab.channels import MBOT_ODOMETRY_RESET, TRUE_POSE
    from lcmtypes import pose2D_t

    resets: list[tuple[float, float, float]] = []
    truth: list[Any] = []
    bus = Bus(stack.lcm_url)
    bus.subscribe(MBOT_ODOMETRY_RESET, pose2D_t, lambda m: resets.append((m.x, m.y, m.theta)))
    bus.subscribe(TRUE_POSE, pose2D_t, truth.append)
    bus.start()
    try:
        x, y = free_point_near_robot(stack, 0.2)
        px, py = map_point_to_page(page, x, y)
        page.click("#mode-pose")
        page.mouse.move(px, py)
        page.mouse.down()
        page.mouse.move(px - 60, py, steps=5)  # page-left = map -x: heading 180 degrees
        page.mouse.up()

        def sent_or_asked() -> bool:  # a pose the scan fits much worse is asked about first
            return bool(resets) or bool(page.evaluate("document.getElementById('dialog').open"))

        wait_for(sent_or_asked, SOON_S, "MBOT_ODOMETRY_RESET or the question")
        if not resets:
            assert "does not fit" in page.locator("#dialog-title").inner_text()
            page.click("#dialog-ok")
        wait_for(lambda: resets, SOON_S, "MBOT_ODOMETRY_RESET")
        scale = page.evaluate("botlab.mapView.view.scale")
        rx, ry, rth = resets[0]
        assert rx == pytest.approx(x, abs=2 / scale + 1e-3)
        assert ry == pytest.approx(y, abs=2 / scale + 1e-3)
        assert abs(math.remainder(rth - math.pi, math.tau)) < 0.05
        # back in goal mode afterwards
        assert "active" in (page.locator("#mode-goal").get_attribute("class") or "")
    finally:
        # the later tests of the module place points by odometry in the world frame: put the
        # odometry back where the robot truly is
        if truth:
            back = {"x": truth[-1].x, "y": truth[-1].y, "theta": truth[-1].theta}
            stack.api("/api/pose", "POST", {**back, "relocate_slam": False})
        bus.stop()


def test_the_dashboard_reconnects_when_the_socket_drops(stack: Stack, page: Any) -> None:
    full_before = page.evaluate("botlab.frames.fullFrames")
    assert full_before >= 1
    page.evaluate("botlab.link.ws.close()")
    page.wait_for_function("document.getElementById('conn').dataset.state !== 'connected'")
    page.wait_for_function(
        "document.getElementById('conn').dataset.state === 'connected'", timeout=10000
    )
    scans = page.evaluate("botlab.store.scanCount")
    page.wait_for_function(f"botlab.store.scanCount > {scans + 2}", timeout=10000)
    # as a late joiner it gets the whole map again
    page.wait_for_function(f"botlab.frames.fullFrames > {full_before}", timeout=10000)


def test_step_test_button_drives_the_bot_and_the_pid_plots_show_the_step(
    stack: Stack, page: Any, artifacts_dir: Path
) -> None:
    from botlab.bus import Bus
    from botlab.channels import MOTION_CMD
    from lcmtypes import motion_cmd_t

    cmds: list[Any] = []
    bus = Bus(stack.lcm_url)
    bus.subscribe(MOTION_CMD, motion_cmd_t, cmds.append)
    bus.start()
    try:
        page.click(".view-tab[data-view=workbench]")
        page.click("text=Forward 1 m")
        wait_for(lambda: cmds, SOON_S, "MOTION_CMD")
        assert cmds[0].kind == motion_cmd_t.FORWARD
        assert cmds[0].distance_m == pytest.approx(1.0)
        assert cmds[0].speed == pytest.approx(float(page.locator("#step-speed").input_value()))
        # the wheel setpoints step up, the measured speeds follow, both plotted
        page.wait_for_function("Math.max(...botlab.pid.data.sp[0]) > 0.1", timeout=10000)
        page.wait_for_function("Math.max(...botlab.pid.data.meas[1]) > 0.1", timeout=10000)
        # the motion's progress reaches the panel
        page.wait_for_function("botlab.store.motion && botlab.store.motion.kind", timeout=10000)
        page.wait_for_timeout(1500)
        page.screenshot(path=str(artifacts_dir / "dashboard-step.png"), full_page=True)
    finally:
        bus.stop()


def test_waypoints_mode_sends_a_mission_with_the_clicked_waypoints(
    stack: Stack, page: Any, artifacts_dir: Path
) -> None:
    a = free_point_near_robot(stack, 0.3)
    b = free_point_near_robot(stack, 0.15)
    page.click("#mode-waypoints")
    for x, y in (a, b):
        page.mouse.click(*map_point_to_page(page, x, y))
    assert page.locator("#wp-count").inner_text() == "2 waypoints"
    page.screenshot(path=str(artifacts_dir / "dashboard-waypoints.png"))
    page.click("#wp-run")

    def sent() -> list[Any]:  # earlier tests' goals are missions of kind "goal"
        return [m for m in stack.api("/api/missions") if m["kind"] == "waypoints"]

    (m,) = wait_for(sent, SOON_S, "a waypoints mission")
    assert len(m["waypoints"]) == 2
    tol_m = 2.0 / page.evaluate("botlab.mapView.view.scale") + 1e-3
    for wp, (x, y) in zip(m["waypoints"], (a, b), strict=True):
        assert wp["x"] == pytest.approx(x, abs=tol_m) and wp["y"] == pytest.approx(y, abs=tol_m)
    # the status shows the mission, and it can be cancelled from the map toolbar
    page.wait_for_function("document.getElementById('mission').textContent.startsWith('waypoints')")
    page.click("#btn-cancel-mission")
    done = wait_for(
        lambda: stack.api(f"/api/missions/{m['id']}")["state"] == "cancelled", SOON_S, "cancelled"
    )
    assert done


def test_gain_editing_sends_the_new_gains_to_the_bot(stack: Stack, page: Any) -> None:
    from botlab.bus import Bus
    from botlab.channels import PID_GAINS_SET
    from lcmtypes import pid_gains_t

    sent: list[Any] = []
    bus = Bus(stack.lcm_url)
    bus.subscribe(PID_GAINS_SET, pid_gains_t, sent.append)
    bus.start()
    try:
        page.click(".view-tab[data-view=workbench]")
        # the form shows the gains the bot reports
        page.wait_for_function("document.querySelector('[name=\"right.kp\"]').value !== ''")
        right_kp = float(page.locator('[name="right.kp"]').input_value())
        page.fill('[name="left.kp"]', "1.25")
        page.fill('[name="right.trim"]', "1.7")
        page.click("#gains button[type=submit]")
        wait_for(lambda: sent, SOON_S, "PID_GAINS_SET")
        assert sent[0].kp[0] == pytest.approx(1.25) and sent[0].kp[1] == pytest.approx(right_kp)
        assert sent[0].trim[1] == pytest.approx(1.7)

        # the bot takes them and reports them back (PID_GAINS), the form keeps showing them
        def reported() -> Any:
            gains = stack.api("/api/pid")
            return gains["reported"] and gains["left"]["kp"] == pytest.approx(1.25)

        wait_for(reported, SOON_S, "the bot to report kp 1.25")
        page.wait_for_timeout(1500)
        assert float(page.locator('[name="left.kp"]').input_value()) == pytest.approx(1.25)
    finally:
        bus.stop()


# JS: which of the map-frame points have the SLAM trace's blue drawn within 2 px
TRACE_DRAWN_AT = """(points) => {
  const c = document.getElementById("map"), ctx = c.getContext("2d");
  const k = c.width / c.clientWidth;
  return points.map(([x, y]) => {
    const [sx, sy] = botlab.mapView.toScreen(x, y);
    const d = ctx.getImageData(Math.round(sx * k) - 2, Math.round(sy * k) - 2, 5, 5).data;
    for (let i = 0; i < d.length; i += 4) {
      if (d[i + 2] > d[i] + 80 && d[i + 1] > d[i] + 40) return true;
    }
    return false;
  });
}"""


def test_a_loop_closure_redraws_the_slam_trail_live_and_for_a_late_joiner(
    stack: Stack, page: Any
) -> None:
    # last in the module: the SLAM pose it sends stays the best pose the server knows
    from botlab import codec
    from botlab.bus import Bus
    from botlab.channels import SLAM_POSE, SLAM_TRAJECTORY
    from botlab.messages import Path2D
    from botlab.types import Pose2D

    meta = page.evaluate("botlab.frames.map.meta")
    x0 = meta["origin_x_m"] + 0.3 * meta["width"] * meta["cell_size_m"]
    y0 = meta["origin_y_m"] + 0.5 * meta["height"] * meta["cell_size_m"]
    turn = 0.3  # SLAM drove 1 m along x, then found it had been heading 0.3 rad to the left

    def corrected(i: float) -> Pose2D:
        return Pose2D(x0 + 0.1 * i * math.cos(turn), y0 + 0.1 * i * math.sin(turn), turn, 1e3 + i)

    old = [[x0 + 0.1 * i, y0] for i in (3.5, 5.5, 7.5)]  # between the points sent
    new = [[corrected(i).x, corrected(i).y] for i in (1.5, 3.5, 5.5, 7.5)]
    bus = Bus(stack.lcm_url)
    try:
        for i in range(10):
            bus.send(SLAM_POSE, codec.POSE, Pose2D(x0 + 0.1 * i, y0, 0.0, 1e3 + i))
            time.sleep(0.05)
        page.wait_for_function(f"({TRACE_DRAWN_AT})({old}).every(Boolean)", timeout=10000)
        bus.send(SLAM_POSE, codec.POSE, corrected(10))  # the scan that closed the loop
        keyframes = Path2D(tuple(corrected(i) for i in (0, 5, 10)), 1e3 + 10)
        bus.send(SLAM_TRAJECTORY, codec.PATH, keyframes)
    finally:
        bus.stop()
    page.wait_for_function(f"({TRACE_DRAWN_AT})({new}).every(Boolean)", timeout=10000)
    assert not any(page.evaluate(TRACE_DRAWN_AT, old)), "the first estimate is gone"
    # a client that joins now (the dashboard reconnecting) gets the corrected trail
    page.evaluate("botlab.store.traces.slam = []; botlab.link.ws.close()")
    page.wait_for_function("botlab.store.traces.slam.length === 11", timeout=10000)
    trail = page.evaluate("botlab.store.traces.slam")
    for (x, y), i in zip(trail, range(11), strict=True):
        assert (x, y) == pytest.approx((corrected(i).x, corrected(i).y), abs=1e-4)
