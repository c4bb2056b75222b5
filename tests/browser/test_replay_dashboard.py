"""Record, replay and SLAM runs in the dashboard, in headless Chromium against the real server
and the fake bot: record 10 s with the Record button while the bot drives, open the recording,
play, pause, seek forwards and back (what is shown is the recorded state at that time, within
one scan), controls locked meanwhile, back to live; then re-run SLAM on it and compare.
Screenshots go to the artifacts folder."""

from __future__ import annotations

import math
import threading
import time
import urllib.error
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from gs_stack import REPO, Stack, recording_station

from botlab import codec
from botlab.bus import Bus
from botlab.recording.timeline import Timeline

pytestmark = [pytest.mark.browser, pytest.mark.slow]

RECORD_S = 10.0
RECORDED_WALL_S: list[float] = []
"""From the click on Record to the click on Stop, s (the recording lasts about that long)."""
SCAN_PERIOD_S = 0.125
"""Longer than one revolution of the sim's LIDAR (8.3 Hz): "within one scan"."""


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("recordings")


@pytest.fixture(scope="module")
def stack(module_lcm_url: str, folder: Path) -> Iterator[Stack]:
    logs = REPO / "artifacts" / "browser-replay"  # the module's own (a second worker's beside)
    with recording_station(module_lcm_url, logs, folder) as s:
        yield s


@pytest.fixture(scope="module")
def page(stack: Stack, browser: Any) -> Iterator[Any]:
    pg = browser.new_page(viewport={"width": 1440, "height": 1200})
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(stack.page_url)
    pg.wait_for_function("document.getElementById('conn').dataset.state === 'connected'")
    pg.wait_for_function("botlab.frames.map.meta !== null && botlab.store.scanCount > 2")
    yield pg
    assert errors == [], f"page errors: {errors}"


def drive(stack: Stack, stop: threading.Event) -> None:
    """Teleop in a slow circle (the bot's watchdog wants a command every 0.5 s)."""
    while not stop.wait(0.2):
        stack.api("/api/velocity", "POST", {"vx": 0.12, "wz": 0.4})
    stack.api("/api/stop", "POST")


@pytest.fixture(scope="module")
def recording(stack: Stack, page: Any, folder: Path) -> Path:
    """10 s recorded with the Record button while the bot drives."""
    stop = threading.Event()
    driver = threading.Thread(target=drive, args=(stack, stop), daemon=True)
    driver.start()
    try:
        started = time.monotonic()
        page.click("#rec-button")
        page.wait_for_function("document.getElementById('rec-button').textContent.includes('Stop')")
        time.sleep(2.0)
        state = page.locator("#rec-state").inner_text()
        assert ".lcm" in state and ("kB" in state or "MB" in state), state  # time and size
        time.sleep(RECORD_S - 2.0)
        page.screenshot(path=str(REPO / "artifacts" / "record.png"))
        page.click("#rec-button")
        RECORDED_WALL_S.append(time.monotonic() - started)
    finally:
        stop.set()
        driver.join()
    page.wait_for_function("document.getElementById('rec-button').textContent.includes('Record')")
    row = page.locator("#rec-body tr[data-name]").first
    row.wait_for()
    name = row.get_attribute("data-name")
    assert name is not None
    return folder / name


def replay_frame(page: Any) -> dict[str, Any]:
    frame: dict[str, Any] = page.evaluate("botlab.timeline.replay")
    return frame


def seek(page: Any, t_s: float) -> None:
    seeks = page.evaluate("botlab.timeline.seeks")
    page.evaluate(
        """(t) => { const s = document.getElementById('tl-scrub'); s.value = String(t);
        s.dispatchEvent(new Event('input')); s.dispatchEvent(new Event('change')); }""",
        t_s,
    )
    page.wait_for_function(f"botlab.timeline.seeks > {seeks}")
    page.wait_for_function(
        f"botlab.timeline.replay && Math.abs(botlab.timeline.replay.t_s - {t_s}) < 0.02"
    )
    # the new view has arrived: its scan and its map
    page.wait_for_function("botlab.store.scan !== null && botlab.frames.map.meta !== null")


def shown_matches_recording(page: Any, log: Path, t_s: float) -> None:
    """The scan and the odometry pose shown are the recorded ones at `t_s`, within one scan."""
    with Timeline(log) as timeline:
        state = timeline.state_at(t_s)
    assert state.scan is not None
    odometry = codec.POSE.decode(state.messages["MBOT_ODOMETRY"].data)
    shown = page.evaluate("({scan: botlab.store.scan, odom: botlab.store.poses.odometry})")
    assert abs(shown["scan"]["t"] - state.scan.t) <= SCAN_PERIOD_S, (shown["scan"]["t"], t_s)
    assert abs(shown["odom"]["t"] - odometry.t) <= SCAN_PERIOD_S
    # the pose shown is the one recorded at its time (the bot drives a circle at 0.12 m/s)
    assert (
        math.hypot(shown["odom"]["x"] - odometry.x, shown["odom"]["y"] - odometry.y)
        < 0.12 * (SCAN_PERIOD_S) + 1e-3
    )


@dataclass
class Listened:
    bus: Bus
    got: list[bytes] = field(default_factory=list)


def listen(stack: Stack, channel: str) -> Listened:
    """What is published on `channel` of the stack's bus from now on."""
    listened = Listened(Bus(stack.lcm_url))
    listened.bus.subscribe_raw(channel, lambda _c, data: listened.got.append(data))
    listened.bus.start()
    return listened


def refused(stack: Stack, path: str, body: Any) -> int:
    """The HTTP status of a control request (409 while replaying)."""
    try:
        stack.api(path, "POST", body)
    except urllib.error.HTTPError as err:
        return int(err.code)
    return 200


def test_record_open_play_pause_and_seek(
    stack: Stack, page: Any, recording: Path, artifacts_dir: Path
) -> None:
    listed = stack.api("/api/recordings")["recordings"]
    (info,) = [r for r in listed if r["name"] == recording.name]
    assert RECORD_S - 0.5 < info["duration_s"] < RECORDED_WALL_S[-1] + 0.5
    assert info["channels"]["LIDAR"]["messages"] > 60

    page.click(f"#rec-body tr[data-name='{recording.name}'] button:text('Open')")
    page.wait_for_function("botlab.timeline.replay && botlab.timeline.replay.open")
    page.wait_for_function("!document.getElementById('timeline').classList.contains('hidden')")
    page.wait_for_function("!document.getElementById('replay').classList.contains('hidden')")
    assert page.locator("#mode-goal").is_disabled() and page.locator(".key").first.is_disabled()
    assert page.locator("#btn-stop").is_enabled()  # STOP always works
    assert refused(stack, "/api/goal", {"x": 0.0, "y": 0.0}) == 409
    commands = listen(stack, "MBOT_VEL_CMD")
    try:  # the teleop keys do nothing: not a velocity, not even a stop on release
        page.keyboard.down("w")
        page.wait_for_timeout(400)
        page.keyboard.up("w")
        page.wait_for_timeout(400)
    finally:
        commands.bus.stop()
    assert commands.got == []

    # play, then pause: the position moves on, then holds
    page.click("#tl-play")
    page.wait_for_function("botlab.timeline.replay.playing && botlab.timeline.replay.t_s > 1.0")
    page.click("#tl-play")
    page.wait_for_function("!botlab.timeline.replay.playing")
    paused_at = replay_frame(page)["t_s"]
    assert 1.0 < paused_at < RECORD_S
    page.wait_for_timeout(600)
    assert replay_frame(page)["t_s"] == paused_at
    shown_matches_recording(page, recording, paused_at)

    for t_s in (7.5, 2.0):  # forwards, then back: that moment's state, not a smear
        seek(page, t_s)
        shown_matches_recording(page, recording, t_s)
        page.screenshot(path=str(artifacts_dir / f"replay-{t_s:.1f}s.png"), full_page=True)
    # the PID plots hold the wheel samples up to then
    assert page.evaluate("botlab.pid.data.t.length") > 0

    page.click("#tl-close")
    page.wait_for_function("botlab.timeline.replay && !botlab.timeline.replay.open")
    page.wait_for_function("!document.getElementById('mode-goal').disabled")
    scans = page.evaluate("botlab.store.scanCount")
    page.wait_for_function(f"botlab.store.scanCount > {scans + 2}")  # live again
    assert refused(stack, "/api/stop", None) == 200


def test_slam_on_the_recording_side_by_side(
    stack: Stack, page: Any, recording: Path, artifacts_dir: Path
) -> None:
    page.click(f"#rec-body tr[data-name='{recording.name}'] button:text('SLAM…')")
    page.wait_for_selector("#slam-dialog[open]")
    page.fill("#slam-params", "hole_width_mm=300")
    page.click("#slam-run")
    page.wait_for_function(
        "document.getElementById('slam-state').textContent.startsWith('done')", timeout=120000
    )
    page.wait_for_function("document.querySelectorAll('.slam-map').length === 2")
    page.wait_for_function("document.querySelector('.slam-map[data-drawn]') !== null")
    comparison = page.evaluate("botlab.slamRuns.comparison")
    assert comparison["has_truth"]  # the fake bot publishes TRUE_POSE
    assert comparison["b_truth"]["relations"]["count"] > 3
    made = comparison["sides"][1]
    assert made["name"].startswith(recording.name.removesuffix(".lcm") + ".slam-")
    assert len(made["trajectory"]) > 60 and made["map"] is not None
    page.screenshot(path=str(artifacts_dir / "slam-compare.png"), full_page=True)
    page.click("#slam-close")
