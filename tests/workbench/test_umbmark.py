"""UMBmark panel data: scatter, ε_θ table, factors, progress; and a session on the fake bot,
in lockstep with the workbench (`server.lockstep.LockstepWaits`: the same run, bit for bit,
on an idle or a loaded machine; the real-time path of the workbench is
`tests/server/test_workbench_api.py`'s, and the browser's UMBmark)."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from bot.calibration.umbmark import CalibrationError, SquareRun, calibrate
from bot.node import SimNodeConfig
from bot.sim.fakebot import SimConfig
from botlab.jsonable import json_schema, to_jsonable
from server.lockstep import Lockstep, LockstepWaits
from server.workbench.node import Workbench
from server.workbench.umbmark import (
    LEGS_PER_SQUARE,
    CalibrationPanel,
    UmbmarkProgress,
    angular_errors,
    calibration_panel,
    progress,
    scatter_set,
)

SQUARE = SimNodeConfig(world="square", sim=SimConfig(lidar_enabled=False))
"""The fake bot in the square room, without LIDAR."""
BEFORE = [
    SquareRun("cw", -0.30, -0.28, 0.01, 0.0, 0.02, -0.10),
    SquareRun("cw", -0.32, -0.30, 0.0, 0.01, 0.03, -0.09),
    SquareRun("ccw", 0.10, -0.12, 0.0, 0.0, -0.40, 0.05),
    SquareRun("ccw", 0.12, -0.10, 0.0, 0.0),  # heading not measured
]


def test_scatter_points_are_the_return_errors_and_centres_match_umbmark() -> None:
    s = scatter_set("before", BEFORE, (1.0, 1.0, 0.08))
    np.testing.assert_allclose(s.cw_error_m, [[-0.31, -0.28], [-0.32, -0.31]])
    assert s.errors.cw_m == pytest.approx((-0.315, -0.295))
    assert s.errors.e_max_syst_m == pytest.approx(math.hypot(-0.315, -0.295))
    np.testing.assert_allclose(s.cw_theta_rad, [0.12, 0.12])
    assert s.ccw_theta_rad[0] == pytest.approx(-0.45) and math.isnan(s.ccw_theta_rad[1])


def test_angular_error_table_rows() -> None:
    cw, ccw = angular_errors(scatter_set("before", BEFORE, (1.0, 1.0, 0.08)))
    assert (cw.direction, ccw.direction) == ("cw", "ccw")
    assert cw.theta_rad == pytest.approx((0.12, 0.12))
    assert cw.mean_rad == pytest.approx(0.12) and cw.std_rad == pytest.approx(0.0, abs=1e-12)
    assert ccw.theta_rad[1] is None
    assert ccw.mean_rad == pytest.approx(-0.45) and ccw.std_rad is None  # one measured


def test_panel_before_after_and_improvement() -> None:
    panel = calibration_panel(BEFORE, (1.0, 1.0, 0.08), side_m=1.0)
    assert panel.after is None and panel.improvement is None and len(panel.angular_errors) == 2
    expected = calibrate(BEFORE, side_m=1.0, track_m=0.08)
    assert panel.result.c_left == expected.c_left and panel.result.track_m == expected.track_m
    after = [SquareRun("cw", 0.01, 0.0), SquareRun("ccw", -0.01, 0.005)]
    full = calibration_panel(BEFORE, (1.0, 1.0, 0.08), side_m=1.0, after=after)
    assert full.after is not None
    assert full.after.factors == (expected.c_left, expected.c_right, expected.track_m)
    assert full.improvement == pytest.approx(
        panel.before.errors.e_max_syst_m / full.after.errors.e_max_syst_m
    )
    assert [r.phase for r in full.angular_errors] == ["before", "before", "after", "after"]
    data = to_jsonable(full)
    assert data["after"]["ccw_error_m"] == [[-0.01, 0.005]]
    assert data["angular_errors"][2]["theta_rad"] == [None]
    assert json_schema(CalibrationPanel)["$defs"]["ScatterSet"]
    with pytest.raises(CalibrationError):
        calibration_panel(BEFORE[:2], (1.0, 1.0, 0.08))


def test_progress_counts_legs_over_both_directions() -> None:
    assert progress("before", "cw", 1, 2, 0).fraction == 0.0
    assert progress("before", "cw", 2, 2, 4).fraction == pytest.approx(12 / 32)
    assert progress("before", "ccw", 2, 2, LEGS_PER_SQUARE).fraction == 1.0
    # in words: which side or turn of the square, not "3/8 legs"
    assert progress("after", "ccw", 1, 2, 3).message == "CCW square 1/2: turn 2 of 4"
    assert progress("before", "cw", 2, 2, 0).message == "CW square 2/2: side 1 of 4"
    assert progress("before", "cw", 2, 2, 6).message == "CW square 2/2: side 4 of 4"
    assert progress("before", "cw", 1, 2, LEGS_PER_SQUARE).message.endswith("square done")


def lockstep_bench() -> tuple[Lockstep, Workbench]:
    """The fake bot and a workbench whose every wait is a step of it (nothing else runs)."""
    stack = Lockstep(SQUARE, nodes=())
    return stack, Workbench(stack.bus, waits=LockstepWaits(stack))


@pytest.mark.slow
def test_umbmark_session_on_the_fake_bot_shrinks_the_scatter() -> None:
    """One CW and one CCW square before and after, the bot driving itself to its marks."""
    stack, bench = lockstep_bench()
    events: list[UmbmarkProgress] = []
    try:
        bench.wait_for_bot()
        panel = bench.umbmark(runs=1, on_progress=events.append)
        shown = bench.apply_calibration(panel.result)
        assert shown.c_left == pytest.approx(panel.result.c_left, rel=1e-5)
        panel = bench.umbmark_after(panel, on_progress=events.append)
        status = bench.odometry_status
    finally:
        stack.close()
    assert stack.sim.bot.collisions == 0
    assert status is not None and status.gyrodometry_enabled  # restored after each phase
    assert panel.after is not None and panel.improvement is not None
    before, after = panel.before.errors, panel.after.errors
    assert before.e_max_syst_m > 0.1  # the uncalibrated bot: a track 3 % too narrow
    assert after.e_max_syst_m < before.e_max_syst_m / 5
    plant = SimConfig().plant
    ratio = plant.wheel_diameter_left_m / plant.wheel_diameter_right_m
    assert panel.result.c_left / panel.result.c_right == pytest.approx(ratio, abs=1e-3)
    assert panel.result.track_m == pytest.approx(0.0825 * 32 / 32.02, rel=0.01)
    theta = {(r.phase, r.direction): r.mean_rad for r in panel.angular_errors}
    assert all(v is not None for v in theta.values())
    assert abs(theta[("after", "ccw")]) < abs(theta[("before", "ccw")]) / 3  # type: ignore[arg-type]
    for phase in ("before", "after"):
        fractions = [e.fraction for e in events if e.phase == phase]
        assert fractions == sorted(fractions) and fractions[-1] == 1.0


def test_a_cancelled_session_stops_and_restores_gyrodometry() -> None:
    stack, bench = lockstep_bench()
    cancel = threading.Event()
    try:
        bench.wait_for_bot()

        def on_progress(event: UmbmarkProgress) -> None:
            if event.legs_done >= 2:
                cancel.set()

        with pytest.raises(CalibrationError, match="cancelled"):
            bench.umbmark(runs=1, on_progress=on_progress, cancel=cancel)
        status = bench.odometry_status
        bench.wait_for_bot()
    finally:
        stack.close()
    assert status is not None and status.gyrodometry_enabled
    assert not stack.sim.bot.onboard.motion.active


def test_the_squares_are_checked_against_the_map_before_driving() -> None:
    from bot.calibration.umbmark import square_starts
    from botlab.types import OccupancyGrid, Pose2D
    from server.workbench.umbmark import square_blocked

    cells = np.full((100, 100), -127, dtype=np.int8)  # 5 m x 5 m of free floor, 5 cm cells
    cells[:, 70] = 127  # a wall at x = 3.5 m
    grid = OccupancyGrid(cells, 0.0, 0.0, 0.05)
    start = Pose2D(2.0, 2.5, 0.0)
    here = {"cw": start, "ccw": start}  # both squares from one spot (a bot placed by hand)
    assert square_blocked(grid, here, 1.0, clearance_m=0.1) is None  # 1 m squares fit
    blocked = square_blocked(grid, here, 1.45, clearance_m=0.1)  # the far side within 5 cm
    assert blocked is not None and blocked.direction == "cw"
    assert blocked.x_m == pytest.approx(3.4, abs=0.05)  # where the path comes near the wall
    # facing the other way the squares go to the left and right of that heading
    cells[40, :] = 127  # a wall at y = 2.0 m: on the right of a robot facing +x
    blocked = square_blocked(grid, here, 1.0, clearance_m=0.1)
    assert blocked is not None and blocked.direction == "cw"
    # the workbench's squares both cover the patch ahead and to the left: a wall on the right
    # is no obstacle to them
    assert square_blocked(grid, square_starts(start, 1.0), 1.0, clearance_m=0.1) is None
    facing_west = Pose2D(2.0, 2.5, math.pi)  # the CW square now goes to +y, the CCW one to -y
    west = {"cw": facing_west, "ccw": facing_west}
    blocked = square_blocked(grid, west, 1.0, clearance_m=0.1)
    assert blocked is not None and blocked.direction == "ccw"
    blocked = square_blocked(grid, square_starts(facing_west, 1.0), 1.0, clearance_m=0.1)
    assert blocked is not None  # to the left of west is -y: the wall at y = 2.0 m
