"""The PID and calibration workbench in real headless Chromium against the fake bot (`square`
world, no LIDAR: nothing here uses it) in lockstep with the workbench (`lockstep_station`: the
server in this process, each wait of a procedure one step of the bot, so what the procedures
measure does not depend on the machine's load): a true step run from the Workbench view
shows its metrics per wheel (the figures the server computed), a second one is overlaid with
it, its CSV downloads; UMBmark from the Calibration view (one square each way) with its
progress, scatter and ε_θ table, the factors applied on request, and the scatter after them
shrinks (kept on a reload); the tuning assistant's proposal, applied only once the dialog is
confirmed. UMBmark goes first: from the world's start pose its squares cover the patch
(1, 1)-(2, 2), clear of the walls even before calibration (the odometry is some 30 cm off after
a square). Screenshots go to artifacts/.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from gs_stack import REPO, LockstepStack, Stack, lockstep_station, wait_for

from bot.world import load_world

pytestmark = [pytest.mark.browser, pytest.mark.slow]


@pytest.fixture(scope="module")
def stack(module_lcm_url: str) -> Iterator[LockstepStack]:
    """UMBmark goes first (and fails on a wall contact). Over LCM in real time (the fake bot at
    4×) its squares could drive into a wall on a machine at load 20 (16×), or measure badly at
    8× (the sim fell to 6×): in lockstep the bot cannot run ahead of the workbench."""
    logs = REPO / "artifacts" / "browser-workbench"
    logs.mkdir(parents=True, exist_ok=True)
    with lockstep_station(module_lcm_url, logs, world="square") as s:
        # the stand-in SLAM map is in the world's frame: odometry onto the world's start too, so
        # the pose the map checks (UMBmark's room) is where the robot is, as with a real SLAM
        start = load_world("square").start
        back = {"x": start.x, "y": start.y, "theta": start.theta, "relocate_slam": False}
        s.api("/api/pose", "POST", back)

        def reset() -> bool:
            s.advance(0.1)  # the bot takes the reset in at its next step
            odometry = s.api("/api/state")["poses"].get("odometry") or {}
            return abs(odometry.get("x", math.inf) - start.x) < 0.01

        wait_for(reset, 20, "the odometry at the world's start")
        yield s


def cells(page: Any, table: str) -> dict[str, list[str]]:
    """A figures table as {row label: [cells]}."""
    rows: list[list[str]] = page.eval_on_selector_all(
        f"{table} tbody tr", "rows => rows.map(r => [...r.children].map(c => c.textContent))"
    )
    return {r[0]: r[1:] for r in rows}


def wait_bot_still(stack: Stack) -> None:
    def still() -> bool:
        if isinstance(stack, LockstepStack):
            stack.advance(0.1)  # the bot moves on only when stepped
        wheels = stack.api("/api/state").get("velocity") or {}
        return abs(wheels.get("vx", 0.0)) < 0.01 and abs(wheels.get("wz", 0.0)) < 0.05

    wait_for(still, 10, "the robot at rest")


def test_umbmark_from_the_calibration_view_shrinks_the_scatter(
    stack: Stack, page: Any, artifacts_dir: Path
) -> None:
    wait_bot_still(stack)
    page.click(".view-tab[data-view=calibration]")
    page.fill("#umb-runs", "1")
    page.fill("#umb-side", "1.0")
    page.click("#umb-run")
    progress = wait_for(
        lambda: page.evaluate("document.getElementById('umb-progress').value"), 30, "progress"
    )
    assert 0.0 < progress <= 1.0
    page.wait_for_selector("#umb-figures table[data-umbmark=theta]", timeout=120000)
    assert page.locator("#umb-scatter circle[data-point^=before]").count() == 2
    theta = cells(page, "#umb-figures table[data-umbmark=theta]")
    assert set(theta) == {"before CW", "before CCW"}
    panel = stack.api("/api/workbench/umbmark")
    for row in panel["angular_errors"]:
        shown = theta[f"before {row['direction'].upper()}"][0]
        assert shown == f"{math.degrees(row['theta_rad'][0]):.2f}"
    before = max(panel["before"]["errors"]["r_cw_m"], panel["before"]["errors"]["r_ccw_m"])

    page.click("#umb-apply")
    page.click("#dialog-ok")
    result = panel["result"]
    wait_for(
        lambda: abs(stack.api("/api/calibration")["status"]["c_left"] - result["c_left"]) < 1e-5,
        10,
        "the factors in force",
    )
    page.click("#umb-after")
    page.wait_for_selector("#umb-scatter circle[data-point^=after]", timeout=120000)
    after_panel = stack.api("/api/workbench/umbmark")
    (artifacts_dir / "calibration-umbmark.json").write_text(json.dumps(after_panel, indent=1))
    after = max(after_panel["after"]["errors"]["r_cw_m"], after_panel["after"]["errors"]["r_ccw_m"])
    assert after < before / 3, (before, after)
    errors = cells(page, "#umb-figures table[data-umbmark=errors]")
    assert errors["E_max,syst (mm)"] == [f"{before * 1000:.1f}", f"{after * 1000:.1f}"]
    page.screenshot(path=str(artifacts_dir / "calibration-umbmark.png"), full_page=True)
    page.reload()
    page.click(".view-tab[data-view=calibration]")
    page.wait_for_selector("#umb-scatter circle[data-point^=after]", timeout=10000)
    assert page.locator("#umb-scatter circle[data-point^=after]").count() == 2  # kept on reload


def test_a_true_step_run_shows_its_metrics_overlay_and_csv(
    stack: Stack, page: Any, artifacts_dir: Path
) -> None:
    page.click(".view-tab[data-view=workbench]")
    page.fill("#run-speed", "0.3")
    page.fill("#run-hold", "1.2")
    page.click("#run-step")
    page.wait_for_selector("#run-metrics table[data-metrics=step]", timeout=30000)
    run_id = page.evaluate("botlab.runs.selected")
    body = stack.api(f"/api/workbench/runs/{run_id}")
    run = body["run"]
    assert run["kind"] == "wheel_step" and run["outcome"] == "done", run["note"]
    shown = cells(page, "#run-metrics table[data-metrics=step]")
    for i, wheel in enumerate(body["metrics"]["wheels"]):
        step = wheel["step"]
        # the table shows the server's figures, in ms and %
        assert shown["rise 10–90 % (ms)"][i] == f"{step['rise_time_s'] * 1000:.0f}"
        assert shown["overshoot (%)"][i] == f"{step['overshoot_pct']:.1f}"
        assert shown["final (m/s)"][i] == f"{step['final']:.3f}"
        assert 0.0 < step["rise_time_s"] < 0.5 and step["final"] == pytest.approx(0.3, abs=0.015)
    setpoint = page.evaluate("botlab.runs.charts[0].data[1]")
    assert max(setpoint) == pytest.approx(0.3, abs=1e-3)  # a true step: 0 then 0.3, no ramp
    assert sorted({round(v, 3) for v in setpoint}) == [0.0, 0.3]

    wait_bot_still(stack)
    page.fill("#run-hold", "0.8")
    page.click("#run-step")
    page.wait_for_function(f"botlab.runs.selected !== {run_id} && botlab.runs.previous !== null")
    assert page.evaluate("botlab.runs.previous.run.id") == run_id
    overlaid = page.evaluate("botlab.runs.charts[0].data[3].filter(v => v !== null).length")
    assert overlaid > 50  # the previous run's measured speed is drawn beside this one's
    assert f"(#{run_id})" in page.inner_text("#run-metrics table[data-metrics=step] thead")
    # the overlays are the user's to pick (issue 22.8): none, or any kept run, also a later one
    second = page.evaluate("botlab.runs.selected")
    page.uncheck(f"#runs-list input[data-overlay='{run_id}']")
    page.wait_for_function("botlab.runs.charts[0].data.length === 3")  # x, setpoint, measured
    assert "(#" not in page.inner_text("#run-metrics table[data-metrics=step] thead")
    page.click(f"#runs-list li[data-run='{run_id}'] .run-pick")  # the first run: it has none
    page.wait_for_function(f"botlab.runs.selected === {run_id}")
    page.check(f"#runs-list input[data-overlay='{second}']")
    page.wait_for_function("botlab.runs.charts[0].data.length === 4")
    assert page.inner_text("#run-title").endswith(f"overlaid #{second}")
    legend = page.inner_text("#run-chart-left [data-legend]")
    assert f"#{second} measured" in legend
    assert f"(#{second})" in page.inner_text("#run-metrics table[data-metrics=step] thead")
    csv = page.evaluate("fetch(document.getElementById('run-csv').href).then(r => r.text())")
    header = next(line for line in csv.splitlines() if not line.startswith("#"))
    assert header.startswith("t_s,left_setpoint_m_s,left_measured_m_s")
    assert page.locator("#runs-list li").count() == 2
    page.screenshot(path=str(artifacts_dir / "workbench-step.png"), full_page=True)


def test_the_tuning_proposal_is_applied_only_after_asking(stack: Stack, page: Any) -> None:
    wait_bot_still(stack)
    page.click(".view-tab[data-view=workbench]")
    gains_before = stack.api("/api/pid")
    page.click("#tune-run")
    page.wait_for_selector("#tune-table table[data-tuning]", timeout=30000)
    proposal = stack.api("/api/workbench/tuning")
    rows = cells(page, "#tune-table table[data-tuning]")
    kp = [proposal["current"][w]["kp"] for w in ("left", "right")]
    new_kp = [proposal["gains"][w]["kp"] for w in ("left", "right")]
    assert rows["kp now → proposed"] == [
        f"{a:.3f} → {b:.3f}" for a, b in zip(kp, new_kp, strict=True)
    ]
    predicted = page.evaluate("botlab.tuning.charts[0].data[3].length")
    assert predicted > 20  # the predicted step with the proposed gains is drawn
    page.click("#tune-apply")
    page.click("#dialog-cancel")  # asked first: nothing is sent when the user says no
    assert stack.api("/api/pid")["left"] == gains_before["left"]
    page.click("#tune-apply")
    page.click("#dialog-ok")
    wait_for(
        lambda: abs(stack.api("/api/pid")["left"]["kp"] - new_kp[0]) < 1e-4 * max(1.0, new_kp[0]),
        10,
        "the proposed gains in force",
    )
    # the Runs panel lists the tuning's staircase and is not left blank, nor after a reload
    # (issue 22.8: it emptied): a page that shows no run shows the newest kept one
    newest = stack.api("/api/workbench/runs")[-1]
    assert newest["kind"] == "identify"
    page.wait_for_selector(f"#runs-list li[data-run='{newest['id']}']")
    assert page.evaluate("botlab.runs.shown !== null")
    page.reload()
    page.click(".view-tab[data-view=workbench]")
    page.wait_for_function(f"botlab.runs.selected === {newest['id']}")
    assert page.locator("#runs-list li[data-run]").count() == len(stack.api("/api/workbench/runs"))
    assert page.inner_text("#run-title").startswith(f"#{newest['id']} staircase")
    assert page.evaluate("botlab.runs.charts[0].data[2].filter((v) => v !== null).length") > 50
