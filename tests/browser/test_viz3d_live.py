"""The 3D view of a running ground station (fake bot + server): it serves viser's client, shows
the map, and a click on its floor sets the goal the server reports (a viser-protocol client)."""

from __future__ import annotations

import asyncio
import math
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from gs_stack import REPO, SOON_S, Stack, ground_station, wait_for
from viser_client import viser_floor_click

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def stack(module_lcm_url: str) -> Iterator[Stack]:
    """One fake bot, server and 3D view for the module."""
    logs = REPO / "artifacts" / "browser-viz3d"  # the module's own (a worker beside)
    logs.mkdir(parents=True, exist_ok=True)
    with ground_station(module_lcm_url, logs, viser=True) as s:
        yield s


def test_the_3d_view_answers_and_a_floor_click_sets_the_goal(stack: Stack) -> None:
    with urllib.request.urlopen(stack.viser_url + "/", timeout=10) as resp:
        page = resp.read().decode()
    assert resp.status == 200 and "<html" in page.lower()
    assert stack.api("/api/state").get("viz3d_url", stack.viser_url).rstrip("/") == stack.viser_url

    assert stack.map_publisher is not None
    world = stack.map_publisher.world
    x, y = 0.6, 0.225  # in the maze's first corridor, east of the start
    assert not world.is_occupied_xy(x, y)
    seen = asyncio.run(
        viser_floor_click(stack.viser_url, x, y, additional_headers=stack.cookie_header)
    )
    assert "FrameMessage:/robot" in seen and "ImageMessage:/map" in seen

    goal = wait_for(lambda: stack.api("/api/goal")["goal"], SOON_S, "the goal from the 3D view")
    assert goal["x"] == pytest.approx(x, abs=1e-3) and goal["y"] == pytest.approx(y, abs=1e-3)
    # no heading given: the server points it from the robot toward the goal
    assert math.isfinite(goal["theta"])


def test_a_click_off_the_map_in_the_3d_view_sets_no_goal(stack: Stack) -> None:
    stack.api("/api/goal", "DELETE")  # an earlier test's goal
    assert stack.api("/api/goal")["goal"] is None
    asyncio.run(
        viser_floor_click(stack.viser_url, 50.0, 50.0, additional_headers=stack.cookie_header)
    )
    assert stack.api("/api/goal")["goal"] is None
    # the view lives on: a good click after the refused one still works
    asyncio.run(
        viser_floor_click(stack.viser_url, 0.6, 0.225, additional_headers=stack.cookie_header)
    )
    wait_for(lambda: stack.api("/api/goal")["goal"], SOON_S, "the goal after a refused one")


@pytest.mark.browser
def test_the_3d_view_renders_in_chromium(stack: Stack, artifacts_dir: Path) -> None:
    from gs_stack import launch_browser
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = launch_browser(pw)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(stack.viser_url + "/")
            page.get_by_text("Connected").first.wait_for(timeout=30000)
            page.get_by_text("click the floor").first.wait_for(timeout=10000)
            assert page.locator("canvas").count() >= 1
            page.wait_for_timeout(3000)  # software WebGL: let the map texture arrive and draw
            page.screenshot(path=str(artifacts_dir / "viz3d.png"))
            assert errors == [], errors
            # lit, not almost black (issue 22.7): the fitted maze's free floor (RGB 226) fills
            # the middle of the view; unlit (an HDRI that cannot load offline) two runs gave 30, 109
            from PIL import Image

            grey = np.asarray(Image.open(artifacts_dir / "viz3d.png").convert("L"), dtype=float)
            h, w = grey.shape
            middle = grey[int(0.4 * h) : int(0.75 * h), int(0.35 * w) : int(0.65 * w)]
            assert float(np.percentile(middle, 75)) > 150, float(np.percentile(middle, 75))
        finally:
            browser.close()
