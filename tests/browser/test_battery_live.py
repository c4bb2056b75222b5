"""The battery in the dashboard, in real headless Chromium against the fake bot and the server:
the fake bot starts on a low battery (`botlab sim --battery-v 10.2`, below the 10.5 V warning),
and the status bar shows its volts and charge estimate in the warning colour while the alerts
list a "battery low" warning.

One fake bot (no LIDAR) and server for the module.
"""

from __future__ import annotations

import re
from collections.abc import Iterator

import pytest
from gs_stack import REPO, SOON_MS, Stack, dashboard_page, ground_station

pytestmark = [pytest.mark.browser, pytest.mark.slow]

START_V = 10.2
"""The sim's battery at the start, V: below the server's 10.5 V warning, above its 9.6 V error."""


@pytest.fixture(scope="module")
def stack(module_lcm_url: str) -> Iterator[Stack]:
    logs = REPO / "artifacts" / "browser-battery"
    logs.mkdir(parents=True, exist_ok=True)
    sim_args = ("--no-lidar", "--battery-v", str(START_V))
    with ground_station(module_lcm_url, logs, viser=False, sim_args=sim_args) as s:
        yield s


def test_a_low_battery_shows_in_the_status_bar_coloured_and_raises_the_alert(
    stack: Stack,
) -> None:
    with dashboard_page(stack, 1440, 900) as page:
        page.wait_for_function(
            "!document.getElementById('battery-readout').classList.contains('hidden')",
            timeout=SOON_MS,
        )
        text = page.text_content("#battery")
        match = re.fullmatch(r"(\d+\.\d\d) V · ~(\d+) %", text or "")
        assert match, text
        volts, percent = float(match[1]), int(match[2])
        assert 9.6 < volts < 10.5  # the sim's start voltage, a little noise and load sag
        # the estimate over 9.0 ... 12.6 V (of the unrounded volts: ±0.005 V is ±0.14 %)
        assert abs(percent - 100 * (volts - 9.0) / 3.6) <= 0.5 + 0.14
        level = page.get_attribute("#battery-readout", "data-level")
        colours = page.evaluate(
            """() => ({ shown: getComputedStyle(document.getElementById("battery")).color,
                 warn: (() => { const e = document.createElement("span");
                   e.style.color = "var(--warn)"; document.body.append(e);
                   const c = getComputedStyle(e).color; e.remove(); return c; })() })"""
        )
        assert level == "low" and colours["shown"] == colours["warn"], colours
        page.wait_for_selector(
            '#alerts-list li.alert.warning.active[data-key="bot:battery"]',
            state="attached",
            timeout=SOON_MS,
        )
        message = page.text_content('#alerts-list li[data-key="bot:battery"] .alert-text') or ""
        assert message.startswith("battery low: ") and "below 10.5 V" in message, message
    stack.check_alive()
    alerts = {a["key"]: a for a in stack.api("/api/state")["alerts"]}
    assert alerts["bot:battery"]["level"] == "warning" and alerts["bot:battery"]["active"]
