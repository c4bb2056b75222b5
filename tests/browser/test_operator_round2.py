"""What a new operator tripped on (issue 22), in real headless Chromium against the fake bot and
the server: a replay with no false alarms and its first map at t = 0, the layout at
1600 x 900, 1280 x 720 and 390 x 844 (no control off the screen sideways, STOP visible without
scrolling, the header one row while a mission runs), and a set pose far from the scan asked
about before it is taken.

One fake bot and server and one browser for the module; the world map stands in for SLAM's.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from gs_stack import (
    REPO,
    SOON_MS,
    SOON_S,
    Stack,
    open_dashboard,
    recording_station,
    wait_for,
)

from botlab import channels as ch
from botlab import codec
from botlab.messages import WheelTelemetry
from botlab.recording.eventlog import write_log
from botlab.types import OccupancyGrid

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CLIPPED = (Path(__file__).parent / "clipped.js").read_text()
"""JS: what leaves the viewport sideways, and buttons or badges whose text is cut."""

T0_US = 1_700_000_000_000_000


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("recordings")


@pytest.fixture(scope="module")
def stack(module_lcm_url: str, folder: Path) -> Iterator[Stack]:
    logs = REPO / "artifacts" / "browser-operator-round2"
    with recording_station(module_lcm_url, logs, folder) as s:
        yield s


def write_clean_log(path: Path, seconds: float, first_map_s: float) -> None:
    """Wheel telemetry at 50 Hz for `seconds` (every message good) and a map each second from
    `first_map_s` on."""
    events: list[tuple[int, str, bytes]] = []
    for i in range(round(seconds * 50) + 1):
        t = i / 50
        wheels = WheelTelemetry(t, (0.1, 0.1), (0.1, 0.1), (0.3, 0.3), (0.0, 0.0))
        events.append(
            (T0_US + round(t * 1e6), ch.WHEEL_TELEMETRY, codec.WHEEL_TELEMETRY.encode(wheels))
        )
    cells = np.full((40, 60), -100, dtype=np.int8)
    cells[0, :] = 120
    t = first_map_s
    while t <= seconds:
        grid = OccupancyGrid(cells, -0.5, -0.5, 0.05, t)
        events.append((T0_US + round(t * 1e6) + 500, ch.SLAM_MAP, codec.GRID.encode(grid)))
        t += 1.0
    events.sort(key=lambda e: e[0])
    write_log(path, events)


def test_a_clean_replay_shows_no_bad_messages_and_its_first_map_at_the_start(
    stack: Stack, page: Any, folder: Path
) -> None:
    write_clean_log(folder / "clean.lcm", 20.0, first_map_s=3.0)
    try:
        stack.api("/api/replay", "POST", {"name": "clean.lcm", "t_s": 0.0})
        page.locator("#timeline").wait_for(state="visible")
        # the first map (3 s in) is shown at t = 0, and the message says from when
        page.wait_for_function("botlab.frames.map.meta && botlab.frames.map.meta.width === 60")
        assert page.locator("#map-empty").is_hidden()
        assert "first" in page.locator("#tl-message").inner_text()
        # a seek long after the start: the 12 s of wheel samples shown, none of them "bad"
        stack.api("/api/replay", "PATCH", {"t_s": 19.0})
        page.wait_for_function("document.getElementById('tl-time').textContent.startsWith('0:19')")
        page.wait_for_function("document.getElementById('rates').textContent.includes('WHEEL')")
        assert "bad" not in page.locator("#rates").inner_text()
        assert page.locator("#tl-message").inner_text() == ""
    finally:
        stack.api("/api/replay", "DELETE")


OFF_SIDEWAYS = """() => {
  // every visible control, and the part of it its clipping boxes show: what lies outside the
  // viewport sideways, or is cut off by a box that clips or scrolls it sideways
  const W = document.documentElement.clientWidth, out = [];
  for (const el of document.querySelectorAll("button, a, select, input, summary, .badge")) {
    if (el.closest("dialog:not([open])") || el.closest(".hidden")) continue;
    if (el.closest("details:not([open])") && !el.closest("summary")) continue;
    const cs = getComputedStyle(el);
    if (cs.display === "none" || cs.visibility === "hidden") continue;
    const r = el.getBoundingClientRect();
    if (!r.width || !r.height) continue;
    let left = 0, right = W;
    for (let a = el.parentElement; a && a !== document.body; a = a.parentElement) {
      if (getComputedStyle(a).overflowX === "visible") continue;
      const b = a.getBoundingClientRect();
      left = Math.max(left, b.left); right = Math.min(right, b.right);
    }
    if (r.left < left - 0.5 || r.right > right + 0.5) {
      const text = (el.textContent || "").trim().slice(0, 16);
      const span = `${r.left.toFixed(0)}..${r.right.toFixed(0)}`;
      const box = `${left.toFixed(0)}..${right.toFixed(0)}`;
      out.push(`${el.id || el.className} "${text}" ${span} of ${box}`);
    }
  }
  return out;
}"""
STOP_IN_VIEW = """() => {
  // a STOP button inside the viewport, not covered, with the page not scrolled
  const H = window.innerHeight, W = document.documentElement.clientWidth;
  for (const id of ["btn-stop-top", "btn-stop"]) {
    const b = document.getElementById(id);
    const r = b.getBoundingClientRect();
    if (!r.width || r.top < 0 || r.left < 0 || r.bottom > H || r.right > W) continue;
    if (document.elementFromPoint(r.left + r.width / 2, r.top + r.height / 2) === b) return id;
  }
  return null;
}"""
SIZES = [(1600, 900), (1280, 720), (390, 844)]


def a_recording(folder: Path) -> str:
    """A recording in the Recordings panel (its row has the most buttons of the side column)."""
    name = "rec-2026-12-25T06-14-00.lcm"
    if not (folder / name).exists():
        write_clean_log(folder / name, 2.0, first_map_s=0.5)
    return name


@pytest.mark.parametrize(("width", "height"), SIZES, ids=[f"{w}x{h}" for w, h in SIZES])
def test_no_control_lies_off_the_screen_sideways_and_stop_is_in_view(
    stack: Stack, browser: Any, folder: Path, artifacts_dir: Path, width: int, height: int
) -> None:
    name = a_recording(folder)
    phone = width < 900
    options = {"has_touch": True, "is_mobile": True, "device_scale_factor": 2} if phone else {}
    pg = open_dashboard(browser, stack, width, height, **options)
    try:
        pg.locator(f"#rec-body tr[data-name='{name}'] button:text('Open')").wait_for()
        pg.wait_for_function("document.querySelectorAll('#rates .rate').length > 3")
        for view in ("drive", "workbench", "calibration"):
            pg.evaluate("window.scrollTo(0, 0)")
            pg.click(f".view-tab[data-view={view}]")
            pg.wait_for_function(
                f"!document.getElementById('view-{view}').classList.contains('hidden')"
            )
            assert pg.evaluate(OFF_SIDEWAYS) == [], view
            assert pg.evaluate(CLIPPED) == [], view
            assert pg.evaluate("document.documentElement.scrollWidth") <= width, view
            assert pg.evaluate(STOP_IN_VIEW) is not None, view
            if not phone:
                assert pg.evaluate("document.querySelector('.topbar').offsetHeight") <= 50
        pg.click(".view-tab[data-view=drive]")
        # the status bar: no channel cut mid-word, the rest behind "+N"
        cut = pg.evaluate(
            """() => { const box = document.getElementById('rates').getBoundingClientRect();
              return [...document.querySelectorAll('#rates .rate:not(.hidden)')]
                .filter((r) => r.getBoundingClientRect().right > box.right + 0.5)
                .map((r) => r.textContent); }"""
        )
        assert cut == []
        if phone:  # the workbench charts are not squashed beside the gains
            pg.click(".view-tab[data-view=workbench]")
            widths = pg.evaluate(
                "[...document.querySelectorAll('#panel-pid .chart')].map((c) => c.offsetWidth)"
            )
            assert min(widths) >= 0.85 * width, widths
            pg.click(".view-tab[data-view=drive]")
        pg.screenshot(path=str(artifacts_dir / f"round2-layout-{width}x{height}.png"))
        assert pg.errors == []
    finally:
        pg.close()


def test_the_top_bar_stop_stops_the_robot(stack: Stack, page: Any) -> None:
    from botlab.bus import Bus
    from botlab.channels import MBOT_VEL_CMD
    from lcmtypes import twist2D_t

    seen: list[tuple[float, float]] = []
    bus = Bus(stack.lcm_url)
    bus.subscribe(MBOT_VEL_CMD, twist2D_t, lambda msg: seen.append((msg.vx, msg.wz)))
    bus.start()
    try:
        stack.api("/api/velocity", "POST", {"vx": 0.1, "wz": 0.0})
        wait_for(lambda: any(vx > 0 for vx, _ in seen), SOON_S, "the forward command")
        page.click("#btn-stop-top")
        wait_for(lambda: seen[-1] == (0.0, 0.0), SOON_S, "a stop on MBOT_VEL_CMD")
    finally:
        bus.stop()


HEADER = """([text, paused]) => {
  // the top bar with `text` as the mission readout and Resume shown, measured before any frame
  // can redraw it; then put back
  const m = document.getElementById("mission"), resume = document.getElementById("btn-resume");
  const [before, hidden] = [m.textContent, resume.classList.contains("hidden")];
  m.textContent = text;
  resume.classList.toggle("hidden", !paused);
  const out = {
    height: document.querySelector(".topbar").offsetHeight,
    cut: m.scrollWidth > m.clientWidth + 1,
    tabs: document.querySelector(".views").getBoundingClientRect().x,
  };
  m.textContent = before;
  resume.classList.toggle("hidden", hidden);
  return out;
}"""
TABS_X = "document.querySelector('.views').getBoundingClientRect().x"


def test_the_header_stays_one_row_when_a_mission_starts(stack: Stack, browser: Any) -> None:
    pg = open_dashboard(browser, stack, 1600, 900)
    try:
        tabs_x = pg.evaluate(TABS_X)
        height = pg.evaluate("document.querySelector('.topbar').offsetHeight")
        assert height <= 50
        body = {"waypoints": [{"x": 1.0, "y": 0.2}, {"x": 2.0, "y": 2.0, "theta": 1.57}]}
        mission = stack.api("/api/missions", "POST", body)
        pg.wait_for_function(
            "document.getElementById('mission').textContent.startsWith('waypoints')"
        )
        assert pg.evaluate("document.querySelector('.topbar').offsetHeight") == height
        assert pg.evaluate(TABS_X) == pytest.approx(tabs_x, abs=1)  # the tabs do not move
        # an exploration's readout (cut to "6 front…" at 1600 px before): whole at 1600 px, one
        # row at 1280 px too
        longest = "exploring · 23.4 m² free · 6 frontiers · next 1.8 m"
        shown = pg.evaluate(HEADER, [longest, False])
        assert shown["height"] == height and not shown["cut"], shown
        assert shown["tabs"] == pytest.approx(tabs_x, abs=1)
        paused = pg.evaluate(HEADER, ["waypoints paused: the pose estimate was set", True])
        assert paused["height"] == height and paused["tabs"] == pytest.approx(tabs_x, abs=1)
        pg.set_viewport_size({"width": 1280, "height": 720})
        shown = pg.evaluate(HEADER, [longest, True])
        assert shown["height"] <= 50, shown
        assert pg.get_attribute("#mission", "title")  # the whole text is one hover away
        assert pg.errors == []
    finally:
        stack.api("/api/stop", "POST", {})
        pg.close()
    assert stack.api(f"/api/missions/{mission['id']}")["state"] != "active"


def drag_pose(page: Any, x: float, y: float, theta: float) -> None:
    """Set-pose mode: press at (x, y) on the map, release toward `theta`."""
    import math

    page.click("#mode-pose")
    sx, sy = page.evaluate(f"botlab.mapView.toScreen({x}, {y})")
    box = page.locator("#map").bounding_box()
    px, py = box["x"] + sx, box["y"] + sy
    page.mouse.move(px, py)
    page.mouse.down()
    page.mouse.move(px + 60 * math.cos(theta), py - 60 * math.sin(theta), steps=5)
    page.mouse.up()


def test_a_set_pose_160_degrees_off_is_asked_about_and_truth_stays(stack: Stack, page: Any) -> None:
    import math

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
        # odometry on the robot's true pose in the world frame: the stand-in map's frame
        wait_for(lambda: truth, SOON_S, "TRUE_POSE")
        x, y, theta = truth[-1].x, truth[-1].y, truth[-1].theta
        stack.api("/api/pose", "POST", {"x": x, "y": y, "theta": theta, "relocate_slam": False})
        fit = f"/api/pose/fit?x={x}&y={y}&theta={theta}"
        wait_for(lambda: (stack.api(fit)["current_fit"] or 0) > 0.8, SOON_S, "the scan on the map")
        resets.clear()
        page.wait_for_function(
            "botlab.store.traces.truth.length > 0 && botlab.store.poses.truth && botlab.store.scan"
        )
        wrong = theta + math.radians(160)
        drag_pose(page, x, y, wrong)
        dialog = page.locator("#dialog")
        dialog.wait_for(state="visible", timeout=SOON_MS)
        assert "does not fit" in page.locator("#dialog-title").inner_text()
        assert "%" in page.locator("#dialog-body").inner_text()  # the fits, in figures
        page.click("#dialog-cancel")  # declined: nothing is sent
        dialog.wait_for(state="hidden")
        page.wait_for_timeout(500)
        assert resets == []
        # the right heading is taken without a question
        drag_pose(page, x, y, theta)
        wait_for(lambda: resets, SOON_S, "MBOT_ODOMETRY_RESET")
        assert not page.locator("#dialog").is_visible()
        assert abs(math.remainder(resets[-1][2] - theta, math.tau)) < 0.1
        # taken anyway: truth is not moved with the wrong estimate (its trace stays, too)
        truth_before = page.evaluate("botlab.store.poses.truth")
        trace_before = page.evaluate("botlab.store.traces.truth.length")
        drag_pose(page, x, y, wrong)
        dialog.wait_for(state="visible", timeout=SOON_MS)
        page.click("#dialog-ok")
        wait_for(lambda: len(resets) == 2, SOON_S, "the second MBOT_ODOMETRY_RESET")
        page.wait_for_timeout(1000)
        truth_after = page.evaluate("botlab.store.poses.truth")
        assert (
            math.hypot(truth_after["x"] - truth_before["x"], truth_after["y"] - truth_before["y"])
            < 0.05
        )
        assert page.evaluate("botlab.store.traces.truth.length") >= trace_before > 0
    finally:
        if truth:  # odometry back on the truth for the other tests
            t = truth[-1]
            back = {"x": t.x, "y": t.y, "theta": t.theta, "relocate_slam": False}
            stack.api("/api/pose", "POST", back)
        stack.api("/api/missions/resume", "POST")
        bus.stop()


def test_a_new_map_resets_the_pose_and_fits_the_view(stack: Stack, page: Any) -> None:
    from botlab.bus import Bus
    from botlab.channels import MBOT_ODOMETRY_RESET, MBOT_SYSTEM_RESET, TRUE_POSE
    from lcmtypes import mbot_slam_reset_t, pose2D_t

    resets: list[Any] = []
    system: list[Any] = []
    truth: list[Any] = []
    bus = Bus(stack.lcm_url)
    bus.subscribe(MBOT_ODOMETRY_RESET, pose2D_t, resets.append)
    bus.subscribe(MBOT_SYSTEM_RESET, mbot_slam_reset_t, system.append)
    bus.subscribe(TRUE_POSE, pose2D_t, truth.append)
    bus.start()
    try:
        page.mouse.move(400, 400)
        page.mouse.wheel(0, -600)  # zoomed in: the view no longer follows the map
        page.wait_for_function("!botlab.mapView.autoFit")
        page.click("#map-new")
        page.locator("#dialog").wait_for(state="visible")
        assert "origin" in page.locator("#dialog-body").inner_text()
        page.click("#dialog-ok")
        wait_for(lambda: resets and system, SOON_S, "MBOT_ODOMETRY_RESET and MBOT_SYSTEM_RESET")
        assert (resets[-1].x, resets[-1].y, resets[-1].theta) == (0.0, 0.0, 0.0)
        assert not system[-1].retain_pose
        page.wait_for_function("botlab.mapView.autoFit")  # fitted, and following the new map
        assert page.evaluate("botlab.store.traces.slam.length") <= 1
    finally:
        if truth:  # odometry back on the truth for the other tests
            t = truth[-1]
            back = {"x": t.x, "y": t.y, "theta": t.theta, "relocate_slam": False}
            stack.api("/api/pose", "POST", back)
        bus.stop()


def test_explore_comes_home_unless_told_not_to_and_says_so(stack: Stack, page: Any) -> None:
    home = page.locator("#explore-home")
    assert home.is_visible() and home.is_checked()  # the choice is in view, README's default
    created = []
    try:
        for want in (True, False):
            home.set_checked(want)
            page.click("#btn-explore")
            mission = wait_for(
                lambda: (
                    (m := stack.api("/api/state")["mission"])
                    and m["kind"] == "explore"
                    and m["id"] not in created  # the new one, not the one just cancelled
                    and m
                ),
                SOON_S,
                "the exploration",
            )
            created.append(mission["id"])
            assert stack.api(f"/api/missions/{mission['id']}")["return_home"] is want
            words = "then back to the start" if want else "stops where it ends"
            page.wait_for_function(
                f"document.getElementById('mission').title.includes({words!r})", timeout=SOON_MS
            )
            stack.api(f"/api/missions/{mission['id']}", "DELETE")
            wait_for(lambda: stack.api("/api/state")["mission"]["state"] != "active", SOON_S, "end")
            # and the dashboard has seen it end (else Explore asks to queue behind it)
            page.wait_for_function(
                "!['active', 'pending'].includes(botlab.store.status?.mission?.state)",
                timeout=SOON_MS,
            )
        # the choice is kept in this browser
        page.reload()
        page.wait_for_function("document.getElementById('conn').dataset.state === 'connected'")
        assert not page.locator("#explore-home").is_checked()
    finally:
        page.evaluate("localStorage.removeItem('botlab.exploreHome')")
        stack.api("/api/stop", "POST", {})
    assert created[0] != created[1]


def test_plot_ticks_show_every_tick_exactly(page: Any) -> None:
    """Ticks of 0.25 read "0.25", not "0.3"; whole ticks keep the axis's decimals."""
    labels = page.evaluate(
        """async () => {
          const { tickFormatter } = await import("./js/charts.js");
          const f = tickFormatter(1);
          return [f(null, [0, 0.25, 0.5, 0.75]), f(null, [0, 1, 2]), f(null, [-0.1, null, 0.1])];
        }"""
    )
    assert labels == [["0.00", "0.25", "0.50", "0.75"], ["0.0", "1.0", "2.0"], ["-0.1", "", "0.1"]]


def test_umbmark_in_the_maze_is_refused_before_the_robot_moves(stack: Stack, page: Any) -> None:
    """The robot stands in the maze's corner: 1 m squares meet its walls, so the map check
    refuses them before a single motion (it touched a wall after 32 s)."""
    page.click(".view-tab[data-view=calibration]")
    page.fill("#umb-side", "1.0")
    page.click("#umb-run")
    toast = page.locator(".toast.err", has_text="do not fit here")
    toast.wait_for(timeout=SOON_MS)
    assert "wall" in toast.inner_text()
    page.click(".view-tab[data-view=drive]")


def test_the_inspector_shows_a_channel_as_a_tree_with_units_and_plots_a_field(
    stack: Stack, page: Any, folder: Path
) -> None:
    page.wait_for_function("document.querySelector('#rates .rate[data-channel=MBOT_ODOMETRY]')")
    # a click on a channel in the status bar (redrawn every second: clicked where it is now)
    page.evaluate("document.querySelector('#rates .rate[data-channel=MBOT_ODOMETRY]').click()")
    page.locator("#inspector").wait_for(state="visible")
    page.wait_for_function("document.getElementById('insp-meta').textContent.includes('Hz')")
    meta = page.locator("#insp-meta").inner_text()
    assert "pose2D_t" in meta and " B" in meta
    row = page.locator("#insp-tree .insp-row", has=page.locator("[data-path=x]"))
    assert row.locator(".insp-unit").inner_text().strip() == "m"
    assert page.evaluate(STOP_IN_VIEW) is not None  # not modal: STOP stays in reach
    # a new message changes the values in place: the number a user presses is not replaced
    # under the pointer before the release (the tree was rebuilt twice a second)
    page.evaluate(
        "window.inspT = document.querySelector('#insp-tree [data-path=t]');"
        "window.inspT0 = window.inspT.textContent"
    )
    page.wait_for_function(
        "document.querySelector('#insp-tree [data-path=t]').textContent !== window.inspT0"
    )
    assert page.evaluate("window.inspT.isConnected")
    page.click("#insp-tree [data-path=x]")
    page.wait_for_function(
        "/\\d+ samples/.test(document.getElementById('insp-field').textContent)"
        " && !document.getElementById('insp-field').textContent.startsWith('0 ')"
    )
    assert page.locator("#insp-chart .uplot canvas").count() >= 1
    assert "(m)" in page.locator("#insp-field").inner_text()
    # in replay it shows the recording: the wheel samples of clean.lcm (t from the log)
    if not (folder / "clean.lcm").exists():
        write_clean_log(folder / "clean.lcm", 20.0, first_map_s=3.0)
    try:
        stack.api("/api/replay", "POST", {"name": "clean.lcm", "t_s": 10.0})
        page.locator("#timeline").wait_for(state="visible")
        page.evaluate("botlab.inspector.open('WHEEL_TELEMETRY')")
        page.locator("#inspector").wait_for(state="visible")
        page.wait_for_function(
            "Math.abs(Number(document.querySelector('#insp-tree [data-path=t]')?.textContent)"
            " - 10) < 0.05"
        )
    finally:
        stack.api("/api/replay", "DELETE")
    page.click("#inspector button[value=close]")
    page.locator("#inspector").wait_for(state="hidden")


def test_clear_traces_empties_every_trail_and_keeps_the_poses(stack: Stack, page: Any) -> None:
    try:
        for _ in range(10):  # the robot drives a small arc: its traces grow
            stack.api("/api/velocity", "POST", {"vx": 0.1, "wz": 0.8})
            page.wait_for_timeout(200)
        page.wait_for_function("botlab.store.traces.odometry.length > 2", timeout=10000)
        page.click("#btn-clear-traces")
        page.wait_for_function("botlab.store.traces.odometry.length <= 2")
        points = stack.api("/api/trajectory?source=odometry")["points"]
        assert len(points) <= 2  # on the server too (every browser's), restarted from here
        assert page.evaluate("botlab.store.poses.odometry") is not None  # the pose stays
    finally:
        stack.api("/api/stop", "POST", {})
