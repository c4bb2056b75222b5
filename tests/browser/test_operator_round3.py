"""The rest of issue 22's operator round, in real headless Chromium against the fake bot and the
server: named layouts (save, switch, export and import as a JSON file, a bad file refused with
its reason); the replay timeline's event markers; map save / load in a Maps panel of its own;
the status bar at 1440 px; Resume and Cancel for the missions a killed server left interrupted.

One fake bot and server and one browser for the module.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from gs_stack import (
    REPO,
    SOON_S,
    Stack,
    ground_station,
    open_dashboard,
)

from botlab import channels as ch
from botlab import codec
from botlab.codes import DiagnosticLevel, ExplorationResult, ExplorationState
from botlab.messages import Diagnostic, ExplorationStatus, Path2D, WheelTelemetry
from botlab.recording.eventlog import write_log
from botlab.types import Pose2D

pytestmark = [pytest.mark.browser, pytest.mark.slow]


T0_US = 1_700_000_000_000_000
CLIPPED = (Path(__file__).parent / "clipped.js").read_text()
"""JS: what leaves the viewport sideways, and buttons or badges whose text is cut."""


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("recordings")


def killed_run(data_dir: Path) -> None:
    """What a killed server left in its missions database: a waypoints mission at its second
    of three waypoints (the first reached) and an exploration waiting behind it."""
    from botlab.jsonable import to_jsonable
    from server.control.mission_store import MissionStore
    from server.core.datadir import DataDir
    from server.model.missions import Mission, WaypointResult

    store = MissionStore(DataDir(data_dir).missions_db, "killed-run/0000")
    drive = Mission("m1", "waypoints", "active", 10.0, [], started_s=10.0, current=1)
    drive.waypoints = [
        WaypointResult(0, 0.5, 0.0, None, reached=True, started_s=10.0, finished_s=20.0),
        WaypointResult(1, 1.0, 0.5, None, started_s=20.0),
        WaypointResult(2, 0.5, 0.5, None),
    ]
    explore = Mission("m2", "explore", "pending", 11.0, [], return_home=True)
    for mission in (drive, explore):
        store.save(to_jsonable(mission), 30.0)
    store.close()


@pytest.fixture(scope="module")
def stack(module_lcm_url: str, folder: Path) -> Iterator[Stack]:
    """The recording station, on a data directory a killed server left two missions in."""
    logs = REPO / "artifacts" / "browser-operator-round3"
    logs.mkdir(parents=True, exist_ok=True)
    data = folder.parent / "round3-data"
    killed_run(data)
    args = ("--recordings-dir", str(folder), "--data-dir", str(data))
    with ground_station(module_lcm_url, logs, viser=False, serve_args=args) as s:
        yield s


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


BARS = """() => {
  // in the top bar and the status bar: visible siblings that overlap; SLAM, plan, guidance cut
  const overlaps = [], cut = [];
  const name = (e) => e.id || e.className;
  for (const bar of document.querySelectorAll(".topbar, .statusbar")) {
    const shown = [...bar.querySelectorAll("*")].filter((e) => {
      const r = e.getBoundingClientRect();
      return r.width > 0 && !e.closest(".hidden") && getComputedStyle(e).visibility !== "hidden";
    });
    for (const e of shown) {
      const r = e.getBoundingClientRect();
      for (const f of shown) {
        if (f === e || f.parentElement !== e.parentElement) continue;
        const q = f.getBoundingClientRect();
        const x = Math.min(r.right, q.right) - Math.max(r.left, q.left);
        const y = Math.min(r.bottom, q.bottom) - Math.max(r.top, q.top);
        if (x > 0.5 && y > 0.5) overlaps.push(`${name(e)} / ${name(f)}`);
      }
    }
  }
  const readouts = ".readout-extra, .readout-extra *";
  for (const e of document.querySelectorAll(readouts)) {
    if (e.getBoundingClientRect().width === 0) cut.push(`${name(e)} not shown`);
    else if (e.scrollWidth > e.clientWidth + 1) cut.push(`${name(e)}: ${e.textContent}`);
  }
  return { overlaps, cut, top: document.querySelector(".topbar").offsetHeight };
}"""


def test_the_status_readouts_are_whole_and_nothing_overlaps_at_1440_px(
    stack: Stack, page: Any
) -> None:
    """Issue 22.2 at 1440 px: SLAM, plan and guidance were squeezed to "i." beside the mission;
    they sit in the status bar, whole, with the battery, and the channel rates fold into the
    room left."""
    from botlab.bus import Bus
    from botlab.codes import GuidanceState, PlanCode, SlamMode
    from botlab.messages import GuidanceStatus, PlannerStatus, SlamStatus

    goal = Pose2D(2.0, 1.5, 0.0)
    bus = Bus(stack.lcm_url)
    try:
        bus.send(ch.SLAM_STATUS, codec.SLAM_STATUS, SlamStatus(SlamMode.LOCALIZATION_ONLY))
        planned = PlannerStatus(PlanCode.PLANNED, goal, num_waypoints=40, path_length_m=12.34)
        bus.send(ch.PLANNER_STATUS, codec.PLANNER_STATUS, planned)
        following = GuidanceStatus(GuidanceState.FOLLOWING, goal, distance_to_goal_m=11.87)
        bus.send(ch.GUIDANCE_STATUS, codec.GUIDANCE_STATUS, following)
        warning = Diagnostic(
            "slam", "match", DiagnosticLevel.WARN, "scan match poor: 0.31 of the best score", 1
        )
        bus.send(ch.DIAGNOSTICS, codec.DIAGNOSTIC, warning)
        page.wait_for_function(
            "document.getElementById('guidance').textContent === 'following 11.87 m'"
            " && document.getElementById('plan').textContent === 'planned 12.34 m'"
            " && document.getElementById('slam-mode').textContent === 'localization_only'"
            " && !document.getElementById('alert-chip').classList.contains('hidden')"
            " && document.getElementById('battery-readout').dataset.level === 'ok'"
            " && document.querySelectorAll('#rates .rate').length > 3"
        )
        page.wait_for_function("document.querySelector('#rates .rates-more').textContent !== ''")
        shown = page.evaluate(BARS)
        assert shown["overlaps"] == [] and shown["cut"] == [], shown
        assert shown["top"] <= 50  # one row
        labels = page.eval_on_selector_all(
            ".statusbar .readout-extra .lbl", "ls => ls.map((l) => l.textContent)"
        )
        assert labels == ["SLAM", "plan", "guidance", "battery"]  # the sim's 12.3 V: ok
        assert page.evaluate(CLIPPED) == []
        # and the longest mission readout is whole in the top bar at this width
        longest = "exploring · 23.4 m² free · 6 frontiers · next 1.8 m"
        mission = page.evaluate(
            """(text) => { const m = document.getElementById("mission"), was = m.textContent;
              m.textContent = text; const cut = m.scrollWidth > m.clientWidth + 1;
              const top = document.querySelector(".topbar").offsetHeight;
              m.textContent = was; return { cut, top }; }""",
            longest,
        )
        assert mission == {"cut": False, "top": shown["top"]}
    finally:
        bus.send(ch.PLANNER_STATUS, codec.PLANNER_STATUS, PlannerStatus(PlanCode.IDLE, goal))
        bus.send(
            ch.GUIDANCE_STATUS, codec.GUIDANCE_STATUS, GuidanceStatus(GuidanceState.IDLE, goal)
        )
        bus.stop()
        stack.api("/api/alerts/ack", "POST", {})


def test_an_interrupted_mission_is_resumed_or_cancelled_from_the_dashboard(
    stack: Stack, page: Any
) -> None:
    """Issue 22: the server side of resuming an interrupted mission had no button."""
    rows = page.locator("#interrupted .interrupted-row")
    rows.first.wait_for()
    assert rows.count() == 2
    assert "m1 (waypoints, 1 of 3 reached)" in rows.nth(0).inner_text()
    assert "m2 (exploration (and home))" in rows.nth(1).inner_text()
    created: list[str] = []
    try:
        page.click("#interrupted [data-resume=m1]")  # asks first: nothing happens on Cancel
        assert "2 waypoints it had not reached" in page.inner_text("#dialog-body")
        page.click("#dialog-cancel")
        assert stack.api("/api/missions/m1")["resumed_as"] is None
        page.click("#interrupted [data-resume=m1]")
        page.click("#dialog-ok")
        page.wait_for_function(
            "document.querySelectorAll('#interrupted .interrupted-row').length === 1"
        )
        taken = stack.api("/api/missions/m1")["resumed_as"]
        assert taken is not None
        created.append(taken)
        new = stack.api(f"/api/missions/{taken}")
        assert new["resumed_from"] == "m1" and [(w["x"], w["y"]) for w in new["waypoints"]] == [
            (1.0, 0.5),
            (0.5, 0.5),
        ]
        page.click("#interrupted [data-cancel=m2]")
        page.click("#dialog-ok")
        page.locator("#interrupted").wait_for(state="hidden")
        assert stack.api("/api/missions/m2")["state"] == "cancelled"
        # the page opened again offers neither
        page.reload()
        page.wait_for_function("document.getElementById('conn').dataset.state === 'connected'")
        page.wait_for_function("botlab.interrupted.drawn !== ''", timeout=SOON_S * 1000)
        assert page.evaluate("botlab.interrupted.missions.length") == 0  # fetched: none left
        assert page.locator("#interrupted").is_hidden()
    finally:
        for mission_id in created:
            stack.api(f"/api/missions/{mission_id}", "DELETE")


SCATTER = """async () => {
  const { axisTicks, drawScatter } = await import("./js/panels/umbmark.js");
  const box = document.createElementNS("http://www.w3.org/2000/svg", "svg");
  document.body.append(box);
  const before = {
    phase: "before",
    cw_error_m: [[0.031, -0.012], [0.028, -0.02]],
    ccw_error_m: [[-0.041, 0.018], [-0.037, 0.022]],
    errors: { cw_m: [0.0295, -0.016], ccw_m: [-0.039, 0.02] },
  };
  drawScatter(box, { before, after: null });
  const read = (axis) => [...box.querySelectorAll(`text[data-tick-${axis}]`)].map((t) =>
    [t.textContent, Number(t.getAttribute("x")), Number(t.getAttribute("y"))]);
  const out = { x: read("x"), y: read("y"), ticks: [4.7, 0.9, 23, 0.25].map((r) => axisTicks(r)) };
  box.remove();
  return out;
}"""


def test_the_umbmark_scatter_has_round_ticks_on_both_axes(page: Any) -> None:
    """Issue 22.8: the scatter had no ticks (only its reach, e.g. "4.7 cm", at the ends)."""
    shown = page.evaluate(SCATTER)
    assert shown["ticks"] == [
        [-4, -2, 0, 2, 4],
        [-0.5, 0, 0.5],
        [-20, -10, 0, 10, 20],
        [-0.2, -0.1, 0, 0.1, 0.2],
    ]
    centre, scale = 170.0, (170.0 - 34.0) / (0.041 * 1.15)  # px per m: the farthest point's reach
    assert [t[0] for t in shown["x"]] == ["-4", "-2", "2", "4"]
    assert [t[0] for t in shown["y"]] == ["-4", "-2", "2", "4"]
    for (text, x, _), (_, _, y) in zip(shown["x"], shown["y"], strict=True):
        v_m = float(text) / 100
        assert x == pytest.approx(centre + v_m * scale, abs=0.01)  # where the value is
        assert y - 4 == pytest.approx(centre - v_m * scale, abs=0.01)  # equal axes
