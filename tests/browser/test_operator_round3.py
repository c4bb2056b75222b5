"""The rest of issue 22's operator round, in real headless Chromium against the fake bot and the
server: named layouts (save, switch, export and import as a JSON file, a bad file refused with
its reason); the replay timeline's event markers; map save / load in a Maps panel of its own.

One fake bot and server and one browser for the module.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from gs_stack import REPO, Stack, ground_station, launch_browser, open_dashboard

from botlab import channels as ch
from botlab import codec
from botlab.codes import DiagnosticLevel, ExplorationResult, ExplorationState
from botlab.messages import Diagnostic, ExplorationStatus, Path2D, WheelTelemetry
from botlab.recording.eventlog import write_log
from botlab.types import Pose2D

pytestmark = [pytest.mark.browser, pytest.mark.slow]


T0_US = 1_700_000_000_000_000


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("recordings")


@pytest.fixture(scope="module")
def stack(module_lcm_url: str, folder: Path) -> Iterator[Stack]:
    logs = REPO / "artifacts" / "browser-operator-round3"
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


def alerts_folded(page: Any) -> bool:
    return bool(
        page.evaluate("document.getElementById('panel-alerts').classList.contains('collapsed')")
    )


def save_layout(page: Any, name: str) -> None:
    page.click("#btn-help")
    page.fill("#layout-name", name)
    page.click("#layout-save")
    page.wait_for_function(
        f"document.getElementById('layout-msg').textContent === 'saved \"{name}\"'"
    )
    page.keyboard.press("Escape")


def test_a_named_layout_is_saved_switched_to_exported_and_imported(
    page: Any, browser: Any, stack: Stack, tmp_path: Path
) -> None:
    assert not alerts_folded(page)
    page.click("#panel-alerts .collapse")
    assert alerts_folded(page)
    save_layout(page, "compact")
    page.click("#panel-alerts .collapse")  # unfolded again: the live layout is not "compact"
    save_layout(page, "open")
    assert not alerts_folded(page)

    page.click("#btn-help")
    page.select_option("#layout-names", "compact")
    page.click("#layout-use")
    assert alerts_folded(page)  # switched: the alerts panel folded as it was saved
    page.select_option("#layout-names", "open")
    page.click("#layout-use")
    assert not alerts_folded(page)

    with page.expect_download() as info:
        page.click("#layout-export")
    path = tmp_path / "layouts.json"
    info.value.save_as(path)
    exported = json.loads(path.read_text())
    assert exported["format"] == "botlab-layouts"
    assert set(exported["layouts"]) == {"compact", "open"}
    assert exported["layouts"]["compact"]["panels"]["alerts"]["collapsed"] is True
    assert exported["layouts"]["open"]["panels"]["alerts"]["collapsed"] is False

    # another browser (its own storage) imports the file and switches to one of its layouts
    other = open_dashboard(browser, stack, 1280, 720)
    try:
        other.click("#btn-help")
        assert other.evaluate("document.getElementById('layout-names').disabled")  # none yet
        other.set_input_files("#layout-import", str(path))
        other.wait_for_function(
            "document.getElementById('layout-msg').textContent.startsWith('imported 2')"
        )
        names = other.evaluate(
            "[...document.getElementById('layout-names').options].map((o) => o.value)"
        )
        assert names == ["compact", "open"]
        assert not alerts_folded(other)
        other.select_option("#layout-names", "compact")
        other.click("#layout-use")
        assert alerts_folded(other)
        assert other.errors == []
    finally:
        other.close()


def layouts_file(layouts: dict[str, Any]) -> bytes:
    return json.dumps({"format": "botlab-layouts", "version": 1, "layouts": layouts}).encode()


BAD_FILES = [
    ("not json", b"{layouts: nope", "not JSON"),
    ("other format", b'{"format": "foxglove", "version": 1, "layouts": {}}', '"format"'),
    (
        "a bad height",
        layouts_file({"tall": {"panels": {"alerts": {"height": -5}}}}),
        'layout "tall" has panel "alerts" with height -5',
    ),
    (
        "an unknown panel",
        layouts_file({"x": {"panels": {"rocket": {}}}}),
        'panel "rocket"',
    ),
    (
        "an unknown view",
        layouts_file({"x": {"view": "cockpit"}}),
        '"cockpit"',
    ),
]


def test_a_bad_layouts_file_is_refused_with_its_reason_and_changes_nothing(page: Any) -> None:
    save_layout(page, "mine")
    before = page.evaluate("localStorage.getItem('botlab.layouts.v1')")
    page.click("#btn-help")
    for label, content, reason in BAD_FILES:
        page.set_input_files(
            "#layout-import",
            files=[{"name": "bad.json", "mimeType": "application/json", "buffer": content}],
        )
        page.wait_for_function(
            "(r) => document.getElementById('layout-msg').textContent.includes(r)", arg=reason
        )
        msg = page.locator("#layout-msg")
        assert msg.text_content().startswith("bad.json refused: "), label
        assert "error" in (msg.get_attribute("class") or ""), label
        assert msg.is_visible(), label
        page.evaluate("document.getElementById('layout-msg').textContent = ''")
        assert page.evaluate("localStorage.getItem('botlab.layouts.v1')") == before, label
    names = page.evaluate(
        "[...document.getElementById('layout-names').options].map((o) => o.value)"
    )
    assert names == ["mine"]


def write_events_log(path: Path) -> None:
    """20 s of wheels; an alert at 4 s, an exploration from 6 s to 16 s, a loop closure at 10 s."""
    us = lambda t_s: T0_US + round(t_s * 1e6)  # noqa: E731
    wheels = codec.WHEEL_TELEMETRY.encode(
        WheelTelemetry(0.0, (0.1, 0.1), (0.1, 0.1), (0.3, 0.3), (0.0, 0.0))
    )
    events = [(us(i / 10), ch.WHEEL_TELEMETRY, wheels) for i in range(201)]
    alert = Diagnostic("slam", "match", DiagnosticLevel.WARN, "scan match poor", 1)
    explore = codec.EXPLORATION_STATUS.encode
    events += [
        (us(4.0), ch.DIAGNOSTICS, codec.DIAGNOSTIC.encode(alert)),
        (
            us(6.0),
            ch.EXPLORATION_STATUS,
            explore(
                ExplorationStatus(ExplorationState.EXPLORING_MAP, ExplorationResult.IN_PROGRESS)
            ),
        ),
        (us(10.0), ch.SLAM_TRAJECTORY, codec.PATH.encode(Path2D((Pose2D(0, 0, 0),)))),
        (
            us(16.0),
            ch.EXPLORATION_STATUS,
            explore(
                ExplorationStatus(
                    ExplorationState.COMPLETED_EXPLORATION, ExplorationResult.COMPLETE
                )
            ),
        ),
    ]
    write_log(path, events)


def test_the_replay_timeline_marks_the_recordings_events_and_a_marker_seeks(
    stack: Stack, page: Any, folder: Path
) -> None:
    write_events_log(folder / "events.lcm")
    try:
        stack.api("/api/replay", "POST", {"name": "events.lcm", "t_s": 0.0})
        page.locator("#timeline").wait_for(state="visible")
        page.wait_for_function("document.querySelectorAll('#tl-marks .tl-mark').length === 4")
        marks = page.evaluate(
            """[...document.querySelectorAll('#tl-marks .tl-mark')].map((m) => {
              const r = m.getBoundingClientRect();
              return {kind: m.dataset.kind, title: m.title, x: r.left + r.width / 2}; })"""
        )
        assert [m["kind"] for m in marks] == [
            "alert",
            "mission_start",
            "loop_closure",
            "mission_end",
        ]
        assert "slam match: scan match poor" in marks[0]["title"]
        assert marks[0]["title"].startswith("0:04.00")
        assert marks[3]["title"] == "0:16.00 exploration completed"
        # each marker sits where its time is along the scrubber
        box = page.evaluate(
            "(() => { const r = document.getElementById('tl-scrub').getBoundingClientRect();"
            " return [r.left, r.right]; })()"
        )
        thumb_px = 16  # the range's ends are half a thumb in from its box
        left, right = box[0] + thumb_px / 2, box[1] - thumb_px / 2
        for mark, t_s in zip(marks, (4.0, 6.0, 10.0, 16.0), strict=True):
            assert abs(mark["x"] - (left + (right - left) * t_s / 20.0)) < 6, (mark, box)
        # a click on the loop closure's marker seeks there
        page.locator("#tl-marks .tl-loop_closure").click()
        page.wait_for_function(
            "document.getElementById('tl-time').textContent.startsWith('0:10.00')"
        )
        page.wait_for_function("botlab.timeline.seeks >= 1")
        assert stack.api("/api/replay")["t_s"] == pytest.approx(10.0, abs=0.01)
    finally:
        stack.api("/api/replay", "DELETE")


MAP_CONTROLS = ("#map-saved", "#map-save", "#map-load", "#map-delete", "#map-new")


def test_map_save_and_load_sit_in_a_maps_panel_of_their_own(stack: Stack, page: Any) -> None:
    assert page.locator("#panel-maps h2").text_content() == "Maps"
    for sel in MAP_CONTROLS:
        assert page.locator(f"#panel-maps {sel}").is_visible(), sel
        assert page.locator(f"#panel-nodes {sel}").count() == 0, sel
    # saving from the panel: the name asked for, the map listed there
    page.once("dialog", lambda d: d.accept("round3-maze"))
    page.click("#map-save")
    page.wait_for_function(
        "[...document.getElementById('map-saved').options].some((o) => o.value === 'round3-maze')",
        timeout=15000,
    )
    assert page.locator("#map-none").is_hidden()
    assert any(m["name"] == "round3-maze" for m in stack.api("/api/maps")["maps"])
    # the panel folds like the others, and the fold is kept
    page.click("#panel-maps .collapse")
    assert page.locator("#map-save").is_hidden()
    page.reload()
    page.wait_for_function("document.getElementById('conn').dataset.state === 'connected'")
    assert page.locator("#map-save").is_hidden()
    page.click("#panel-maps .collapse")
    assert page.locator("#map-save").is_visible()
