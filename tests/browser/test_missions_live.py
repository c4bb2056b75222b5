"""Honest missions in real Chromium against the whole stack: the fake bot at `--speed 4`, the
server supervising SLAM, the planner, guidance and the explorer (no stand-in map), all on the
sim's clock (`botlab serve --sim-time`: the nodes' and the server's timers count sim seconds,
however the machine's load paces the sim).

An exploration started from the dashboard shows the explorer's real figures (known free area,
frontiers left, distance to the goal), and they rise; a goal clicked into unknown space during it
is asked about (unknown space, and the end of the exploration) and not sent when declined; the
Cancel button ends it and leaves no goal, path or mission text behind. Screenshots go to
artifacts/.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from gs_stack import REPO, SOON_MS, Stack, ground_station, open_dashboard, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.slow]

SPEED = 4.0
"""Sim speed-up: the map grows quickly, and SLAM (newest scan only) keeps up on 2 cores."""
FREE_AREA = re.compile(r"exploring · ([0-9.]+) m² free · (\d+) frontiers?")


@pytest.fixture(scope="module")
def stack(module_lcm_url: str) -> Iterator[Stack]:
    logs = REPO / "artifacts" / "browser-missions"
    logs.mkdir(parents=True, exist_ok=True)
    with ground_station(
        module_lcm_url,
        logs,
        viser=False,
        nodes="slam,planner,guidance,explorer",
        speed=SPEED,
        publish_map=False,
        sim_time=True,
    ) as s:
        for name in ("slam", "planner", "guidance", "explorer"):
            assert "--sim-time" in s.api(f"/api/nodes/{name}")["argv"], name
        yield s


@pytest.fixture
def page(stack: Stack, browser: Any) -> Iterator[Any]:
    """A dashboard page of the test's own (its own browser context) in the module's chromium;
    it must have had no errors."""
    pg = open_dashboard(browser, stack, 1280, 800)
    try:
        yield pg
        assert pg.errors == [], f"page errors: {pg.errors}"
    finally:
        pg.close()


def free_area(page: Any) -> tuple[float, int] | None:
    m = FREE_AREA.search(page.locator("#mission").inner_text())
    return None if m is None else (float(m.group(1)), int(m.group(2)))


def unknown_point(page: Any) -> tuple[float, float]:
    """A map point the SLAM map has not seen, inside the grid (page coordinates)."""
    found = page.evaluate(
        """() => {
          const L = botlab.frames.map, m = L.meta, v = botlab.mapView;
          const box = document.getElementById('map').getBoundingClientRect();
          for (let r = m.height - 1; r >= 0; r -= 3) for (let c = m.width - 1; c >= 0; c -= 3) {
            if (L.cells[r * m.width + c] !== 0) continue;
            const x = m.origin_x_m + (c + 0.5) * m.cell_size_m;
            const y = m.origin_y_m + (r + 0.5) * m.cell_size_m;
            const [sx, sy] = v.toScreen(x, y);
            const inside = sx > 20 && sy > 20 && sx < box.width - 20 && sy < box.height - 60;
            if (inside) return [box.x + sx, box.y + sy];
          }
          return null;
        }"""
    )
    assert found is not None, "no unknown cell in view"
    return found[0], found[1]


def test_exploration_progress_rises_a_goal_in_unknown_space_asks_and_cancel_leaves_nothing(
    stack: Stack, page: Any, artifacts_dir: Path
) -> None:
    page.click("#btn-explore")
    try:
        first = wait_for(lambda: free_area(page), 60.0, "the exploration's figures")
    except AssertionError as exc:
        text = page.locator("#mission").inner_text()
        mission = stack.api("/api/state")["mission"]
        raise AssertionError(f"{exc}: mission {text!r}, {mission}") from None
    assert page.locator("#mission").inner_text().count("%") == 0  # no made-up share
    # the known free area grows as the robot drives (the figures come from the explorer)
    grown = wait_for(
        lambda: (a := free_area(page)) and a[0] >= first[0] + 1.0 and a,
        90.0,
        f"the known free area to grow from {first[0]} m²",
        period_s=0.5,
    )
    state = stack.api("/api/state")
    figures = state["mission"]["exploration"]
    assert figures["known_free_m2"] >= grown[0] - 0.5 and figures["goals_sent"] >= 1
    assert state["mission"]["progress"] is None
    page.screenshot(path=str(artifacts_dir / "mission-exploring.png"))

    # a goal into unknown space while exploring: both reasons asked about; declining sends none
    def goals() -> list[str]:
        return [m["id"] for m in stack.api("/api/missions") if m["kind"] == "goal"]

    goals_before = goals()
    page.wait_for_function("botlab.frames.map.meta !== null")  # the map in view (a slow page)
    x, y = unknown_point(page)
    page.mouse.click(x, y)
    dialog = page.locator("#dialog")
    dialog.wait_for(state="visible", timeout=SOON_MS)
    body = page.locator("#dialog-body").inner_text()
    assert "unknown space" in body and "cancels the running exploration" in body
    assert re.search(r"\d+\.\d m from the robot", body), body
    page.screenshot(path=str(artifacts_dir / "mission-goal-question.png"))
    page.click("#dialog-cancel")
    page.wait_for_timeout(500)
    assert goals() == goals_before
    assert stack.api("/api/state")["mission"]["state"] == "active"

    # Cancel: no goal, no path, no mission text, the planner idle
    page.click("#btn-cancel-mission")
    wait_for(lambda: page.locator("#mission").inner_text() == "idle", 10.0, "mission text idle")

    def nothing_left() -> bool:
        s = stack.api("/api/state")
        return s["goal"] is None and s["path_length"] == 0 and s["mission"]["state"] == "cancelled"

    wait_for(nothing_left, 15.0, "no goal and no path after the cancel")
    page.wait_for_function("botlab.store.goal === null && botlab.store.path.length === 0")
    wait_for(lambda: page.locator("#plan").inner_text() in ("idle", "—"), 10.0, "the planner idle")
    page.wait_for_timeout(3000)  # nothing comes back: the planner was told to forget the goal
    later = stack.api("/api/state")
    assert later["goal"] is None and later["path_length"] == 0
    assert page.evaluate("botlab.store.goal") is None
    page.screenshot(path=str(artifacts_dir / "mission-cancelled.png"))


def test_stopping_or_restarting_slam_asks_first(stack: Stack, page: Any) -> None:
    row = page.locator("#nodes-body tr[data-node=slam]")
    row.locator(".badge.running").wait_for(timeout=20000)
    pid = stack.api("/api/nodes/slam")["pid"]
    for action, title in (("stop", "Stop SLAM?"), ("restart", "Restart SLAM?")):
        row.locator(f"button[data-action={action}]").click()
        page.locator("#dialog").wait_for(state="visible", timeout=SOON_MS)
        assert page.locator("#dialog-title").inner_text() == title
        page.click("#dialog-cancel")
        page.locator("#dialog").wait_for(state="hidden")
    page.wait_for_timeout(500)
    node = stack.api("/api/nodes/slam")
    assert node["state"] == "running" and node["pid"] == pid  # declined: untouched
