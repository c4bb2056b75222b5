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
from gs_stack import REPO, Stack, ground_station, launch_browser, open_dashboard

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
    logs.mkdir(parents=True, exist_ok=True)
    args = ("--recordings-dir", str(folder))
    with ground_station(module_lcm_url, logs, viser=False, serve_args=args) as s:
        yield s


@pytest.fixture(scope="module")
def browser(stack: Stack) -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        chromium = launch_browser(pw)
        try:
            yield chromium
        finally:
            chromium.close()


@pytest.fixture
def page(browser: Any, stack: Stack) -> Iterator[Any]:
    pg = open_dashboard(browser, stack, 1440, 900)
    yield pg
    assert pg.errors == [], f"page errors: {pg.errors}"
    pg.close()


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
