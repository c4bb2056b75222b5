"""UMBmark calibration: the formulas by hand, on an exact kinematic model, on the fake bot, CLI."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import pytest

from bot.calibration.cli import read_runs
from bot.calibration.sim import (
    UmbmarkConfig,
    apply_calibration,
    benchmark,
    measure_umbmark,
    run_umbmark,
)
from bot.calibration.umbmark import (
    CalibrationError,
    Direction,
    SquareRun,
    calibrate,
    diameter_ratio,
    error_angles,
    square_starts,
    track_ratio,
    umbmark_errors,
)
from bot.node import SimNode
from bot.sim import FakeBot
from bot.sim.fakebot import SimConfig
from bot.sim.physics import PlantConfig
from bot.sim.tour import drive_tour, plan_tour
from bot.world import load_world
from botlab.bus import Bus
from botlab.cli import main
from botlab.messages import OdometryStatus
from botlab.types import Pose2D
from server.eval.metrics import ate

NOMINAL_D_M = 0.032
NOMINAL_TRACK_M = 0.080
DIRECTIONS: tuple[Direction, Direction] = ("cw", "ccw")

# -- the formulas, worked by hand ------------------------------------------------------------

# Two runs each way. CW errors (-0.05, -0.07) and (-0.07, -0.05): centre (-0.06, -0.06).
# CCW: true (0.03, -0.02) with odometry at (0.01, 0), twice: error (0.02, -0.02).
# With L = 1 m:  α = (x_cw + x_ccw)/(-4L) = (-0.06 + 0.02)/-4 = 0.01 rad
#                  = (y_cw - y_ccw)/(-4L) = (-0.06 + 0.02)/-4 = 0.01 rad
#                β = (x_cw - x_ccw)/(-4L) = (-0.06 - 0.02)/-4 = 0.02 rad
#                  = (y_cw + y_ccw)/(-4L) = (-0.06 - 0.02)/-4 = 0.02 rad
# E_b = 90°/(90° - α) = 1.5707963/1.5607963 = 1.0064070, b = 0.08 · E_b = 0.0805126 m
# R = (L/2)/sin(β/2) = 0.5/0.0099998 = 50.00083 m
# E_d = (R + b/2)/(R - b/2) = 50.04109/49.96058 = 1.0016115
# c_L = 2/(E_d + 1) = 0.9991949,  c_R = 2/(1/E_d + 1) = 1.0008051
HAND_RUNS = [
    SquareRun("cw", -0.05, -0.07),
    SquareRun("cw", -0.07, -0.05),
    SquareRun("ccw", 0.03, -0.02, 0.01, 0.0),
    SquareRun("ccw", 0.03, -0.02, 0.01, 0.0),
]


def test_benchmark_centres_and_e_max_by_hand() -> None:
    e = umbmark_errors(HAND_RUNS)
    assert e.cw_m == pytest.approx((-0.06, -0.06))
    assert e.ccw_m == pytest.approx((0.02, -0.02))
    assert e.r_cw_m == pytest.approx(0.06 * math.sqrt(2))
    assert e.r_ccw_m == pytest.approx(0.02 * math.sqrt(2))
    assert e.e_max_syst_m == pytest.approx(0.06 * math.sqrt(2))
    # CW runs lie 0.01·√2 from their centre, CCW runs on theirs: RMS over 4 = 0.01.
    assert e.spread_m == pytest.approx(0.01)
    assert e.runs == (2, 2)


def test_calibration_by_hand() -> None:
    r = calibrate(HAND_RUNS, side_m=1.0)
    assert error_angles(r.errors, 1.0) == pytest.approx((0.01, 0.02))
    assert (r.alpha_rad, r.beta_rad) == pytest.approx((0.01, 0.02))
    assert r.e_b == pytest.approx(1.0064070, abs=1e-7)
    assert r.track_m == pytest.approx(0.0805126, abs=1e-7)
    assert r.e_d == pytest.approx(1.0016115, abs=1e-7)
    assert r.c_left == pytest.approx(0.9991949, abs=1e-7)
    assert r.c_right == pytest.approx(1.0008051, abs=1e-7)
    assert r.previous == (1.0, 1.0, NOMINAL_TRACK_M)


def test_corrections_compose_with_the_factors_in_force() -> None:
    base = calibrate(HAND_RUNS)
    again = calibrate(HAND_RUNS, c_left=1.01, c_right=0.99, track_m=0.082)
    assert again.c_left == pytest.approx(1.01 * base.c_left, rel=1e-4)
    assert again.c_right == pytest.approx(0.99 * base.c_right, rel=1e-4)
    assert again.track_m == pytest.approx(0.082 * base.e_b)


def test_no_error_means_no_correction() -> None:
    runs = [SquareRun("cw", 0.0, 0.0), SquareRun("ccw", 0.1, 0.2, 0.1, 0.2)]
    r = calibrate(runs, c_left=1.002, c_right=0.998, track_m=0.081)
    assert (r.c_left, r.c_right, r.track_m) == pytest.approx((1.002, 0.998, 0.081))
    assert diameter_ratio(0.0, 1.0, 0.08) == 1.0
    assert track_ratio(0.0) == 1.0


@pytest.mark.parametrize(
    "runs",
    [
        [SquareRun("cw", 0.1, 0.1)],
        [SquareRun("ccw", 0.1, 0.1)],
        [SquareRun("cw", math.nan, 0.1), SquareRun("ccw", 0.0, 0.0)],
        [SquareRun("cw", 0.1, math.inf), SquareRun("ccw", 0.0, 0.0)],
    ],
)
def test_bad_runs_are_refused(runs: list[SquareRun]) -> None:
    with pytest.raises(CalibrationError):
        calibrate(runs)


def test_impossible_settings_are_refused() -> None:
    with pytest.raises(CalibrationError):
        calibrate(HAND_RUNS, side_m=0.0)
    with pytest.raises(CalibrationError):
        calibrate(HAND_RUNS, track_m=-0.08)
    with pytest.raises(CalibrationError):
        track_ratio(2.0)


# -- an exact kinematic model: an ideal robot that drives the square by its odometry ----------


Pose3 = tuple[float, float, float]


def _arc(pose: Pose3, d_left: float, d_right: float, track: float) -> Pose3:
    x, y, th = pose
    ds, dth = 0.5 * (d_left + d_right), (d_right - d_left) / track
    chord = ds if dth == 0 else 2 * ds / dth * math.sin(dth / 2)
    mid = th + dth / 2
    return x + chord * math.cos(mid), y + chord * math.sin(mid), th + dth


def model_run(
    direction: Direction,
    *,
    diameters_m: tuple[float, float],
    true_track_m: float,
    factors: tuple[float, float, float] = (1.0, 1.0, NOMINAL_TRACK_M),
    side_m: float = 1.0,
) -> SquareRun:
    """The true end of a square the odometry drove perfectly (odometry ends at the origin).

    A wheel's true distance is D/(c·D_nominal) times the odometry's; on a leg both odometry
    distances are L, in a turn of φ they are ∓φ·b_used/2.
    """
    c_l, c_r, b_used = factors
    k_l = diameters_m[0] / (c_l * NOMINAL_D_M)
    k_r = diameters_m[1] / (c_r * NOMINAL_D_M)
    phi = math.pi / 2 if direction == "ccw" else -math.pi / 2
    pose = (0.0, 0.0, 0.0)
    for _ in range(4):
        pose = _arc(pose, k_l * side_m, k_r * side_m, true_track_m)
        half = phi * b_used / 2
        pose = _arc(pose, -k_l * half, k_r * half, true_track_m)
    return SquareRun(direction, pose[0], pose[1])


@pytest.mark.parametrize(
    ("diameters_m", "true_track_m"),
    [
        ((0.03212, 0.03192), 0.0825),  # the fake bot: left larger, wide track
        ((0.0319, 0.0321), 0.0790),  # right larger, narrow track
        ((0.0320, 0.0320), 0.0840),  # track only
        ((0.0322, 0.0320), 0.0800),  # diameters only
    ],
)
def test_recovers_the_model_robot(diameters_m: tuple[float, float], true_track_m: float) -> None:
    def runs(factors: Pose3) -> list[SquareRun]:
        return [
            model_run(d, diameters_m=diameters_m, true_track_m=true_track_m, factors=factors)
            for d in DIRECTIONS
        ]

    d_mean = sum(diameters_m) / 2
    # Exact values: the odometry is right when c = D/D_mean and b = true track · D_nom/D_mean.
    want = (diameters_m[0] / d_mean, diameters_m[1] / d_mean, true_track_m * NOMINAL_D_M / d_mean)
    first = calibrate(runs((1.0, 1.0, NOMINAL_TRACK_M)))
    # One pass is first-order: the ratio of factors within 3e-4, the track within 0.5 %.
    assert first.c_left / first.c_right == pytest.approx(want[0] / want[1], abs=3e-4)
    assert first.track_m == pytest.approx(want[2], rel=5e-3)
    assert first.c_left * first.c_right == pytest.approx(want[0] * want[1], abs=1e-4)
    # A second pass from the first's factors leaves only second-order residue.
    second = calibrate(
        runs((first.c_left, first.c_right, first.track_m)),
        c_left=first.c_left,
        c_right=first.c_right,
        track_m=first.track_m,
    )
    assert (second.c_left, second.c_right) == pytest.approx(want[:2], abs=2e-6)
    assert second.track_m == pytest.approx(want[2], rel=2e-5)
    assert second.errors.e_max_syst_m < first.errors.e_max_syst_m / 10


def test_model_signs_follow_rep103() -> None:
    # A left wheel larger than the right makes the robot curve clockwise (β < 0); a true track
    # wider than the one in use makes every turn fall short (α > 0).
    curve = calibrate(
        [
            model_run(d, diameters_m=(0.03205, 0.03195), true_track_m=NOMINAL_TRACK_M)
            for d in DIRECTIONS
        ]
    )
    assert curve.beta_rad < 0 < curve.c_left - curve.c_right
    assert abs(curve.alpha_rad) < abs(curve.beta_rad) / 10  # second order only
    wide = calibrate(
        [model_run(d, diameters_m=(0.032, 0.032), true_track_m=0.084) for d in DIRECTIONS]
    )
    assert wide.alpha_rad > 0
    assert wide.track_m > NOMINAL_TRACK_M
    assert wide.beta_rad == pytest.approx(0.0, abs=1e-9)


# -- on the fake bot --------------------------------------------------------------------------


def square_bot(seed: int = 0) -> FakeBot:
    return FakeBot(load_world("square"), seed=seed, config=SimConfig(lidar_enabled=False))


def sim_truth(plant: PlantConfig) -> tuple[float, float, float]:
    """(c_L, c_R, track) that make the odometry exact, in UMBmark's convention (mean D kept)."""
    d_l, d_r = plant.wheel_diameter_left_m, plant.wheel_diameter_right_m
    d_mean = 0.5 * (d_l + d_r)
    return d_l / d_mean, d_r / d_mean, plant.track_m * NOMINAL_D_M / d_mean


def test_both_squares_cover_the_same_patch() -> None:
    starts = square_starts(Pose2D(1.0, 1.0, 0.0), 1.0)
    assert (starts["ccw"].x, starts["ccw"].y) == (1.0, 1.0)
    assert (starts["cw"].x, starts["cw"].y) == pytest.approx((1.0, 2.0))
    turned = square_starts(Pose2D(0.0, 0.0, math.pi / 2), 0.5)["cw"]
    assert (turned.x, turned.y) == pytest.approx((-0.5, 0.0))


def test_umbmark_on_the_fake_bot_finds_its_true_wheels_and_track() -> None:
    bot = square_bot()
    before = bot.onboard.odometry.config
    result = run_umbmark(bot, runs=3)
    assert bot.onboard.odometry.config == before  # measuring changes nothing; gyro restored
    assert bot.collisions == 0
    assert result.errors.runs == (3, 3)
    c_l, c_r, track = sim_truth(bot.config.plant)
    assert result.c_left == pytest.approx(c_l, abs=3e-4)
    assert result.c_right == pytest.approx(c_r, abs=3e-4)
    assert result.c_left / result.c_right == pytest.approx(
        bot.config.plant.wheel_diameter_left_m / bot.config.plant.wheel_diameter_right_m, abs=3e-4
    )
    assert result.track_m == pytest.approx(track, rel=5e-3)
    apply_calibration(bot, result)
    after = benchmark(bot, UmbmarkConfig(runs=3))
    assert after.e_max_syst_m < result.errors.e_max_syst_m / 10
    assert bot.onboard.odometry.config.c_left == result.c_left


def test_heading_errors_follow_the_two_error_types() -> None:
    """ε_θ of a square: 4(β − α) counter-clockwise, 4(β + α) clockwise (each turn short by α,
    each leg turning β), measured apart from the positions the factors come from."""
    bot = square_bot()
    runs = measure_umbmark(bot, UmbmarkConfig(runs=1))
    result = calibrate(runs)
    for run in runs:
        sign = -1.0 if run.direction == "ccw" else 1.0
        expected = 4 * (result.beta_rad + sign * result.alpha_rad)
        assert run.error_theta_rad == pytest.approx(expected, abs=0.02)
    assert SquareRun("cw", 0.0, 0.0).error_theta_rad is None  # a tape gives no heading


@pytest.mark.slow
def test_calibrated_odometry_tours_the_maze_far_better() -> None:
    result = run_umbmark(square_bot(seed=2), runs=2)
    maze = load_world("maze")
    tour = plan_tour(maze)

    def tour_ate(calibrated: bool) -> tuple[float, float]:
        bot = FakeBot(maze, seed=0, config=SimConfig(lidar_enabled=False))
        if calibrated:
            apply_calibration(bot, result)
        out = drive_tour(bot, tour, 180.0)
        assert bot.collisions == 0
        a = ate([maze.start.compose(p) for p in out.odometry], out.truth)
        return a.rmse_m, a.heading_rmse_rad

    raw_m, raw_rad = tour_ate(False)
    cal_m, cal_rad = tour_ate(True)
    assert cal_m < raw_m / 3
    assert cal_rad < raw_rad / 3


# -- command line -----------------------------------------------------------------------------


def test_cli_calibrates_the_fake_bot(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "--runs", "1", "--passes", "1", "--seed", "4"]) == 0
    text = capsys.readouterr().out
    lines = {line.split()[0]: line for line in text.splitlines() if line.strip()}
    before = float(lines["before"].split("E_max,syst")[1].split()[0])
    after = float(lines["after"].split("E_max,syst")[1].split()[0])
    assert after < before / 10
    assert "c_L" in lines["factors"] and "track" in lines["factors"]


def test_cli_reads_measured_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "runs.csv"
    csv.write_text(
        "direction,true_x_m,true_y_m,odometry_x_m,odometry_y_m\n"
        "cw,-0.05,-0.07  # first\ncw,-0.07,-0.05\n\nccw,0.03,-0.02,0.01,0\nCCW,0.03,-0.02,0.01,0\n"
    )
    assert read_runs(csv) == HAND_RUNS
    assert main(["calibrate", "--measurements", str(csv)]) == 0
    assert "c_L 0.999195  c_R 1.000805  track 0.080513 m" in capsys.readouterr().out


@pytest.mark.parametrize("line", ["cw,0.1", "up,0.1,0.2", "cw,0.1,zero", "cw,1,2,3"])
def test_cli_refuses_a_bad_measurement_line(tmp_path: Path, line: str) -> None:
    csv = tmp_path / "runs.csv"
    csv.write_text(f"ccw,0,0\n{line}\n")
    with pytest.raises(CalibrationError, match=r"runs\.csv:2"):
        read_runs(csv)
    assert main(["calibrate", "--measurements", str(csv)]) == 2


def test_cli_applies_the_factors_to_a_running_bot(tmp_path: Path, lcm_url: str) -> None:
    from bot.node import SimNodeConfig, start_sim_thread

    csv = tmp_path / "runs.csv"
    csv.write_text("cw,-0.06,-0.06\nccw,0.02,-0.02\n")
    sim = SimConfig(lidar_enabled=False)
    node, thread, stop = start_sim_thread(
        SimNodeConfig(world="square", speed=1.0, lcm_url=lcm_url, duration_s=60.0, sim=sim)
    )
    try:
        code = main(["calibrate", "--measurements", str(csv), "--apply-to-url", lcm_url])
    finally:
        stop.set()
        thread.join(timeout=10)
        node.bus.stop()
    assert code == 0
    cfg = node.bot.onboard.odometry.config
    expected = calibrate(read_runs(csv))
    assert cfg.c_left == pytest.approx(expected.c_left, rel=1e-6)
    assert cfg.c_right == pytest.approx(expected.c_right, rel=1e-6)
    assert cfg.track_m == pytest.approx(expected.track_m, rel=1e-6)
    assert cfg.gyrodometry


def test_cli_apply_without_a_bot_fails_clearly(tmp_path: Path, lcm_url: str) -> None:
    csv = tmp_path / "runs.csv"
    csv.write_text("cw,-0.06,-0.06\nccw,0.02,-0.02\n")
    argv = ["calibrate", "--measurements", str(csv), "--apply-to-url", lcm_url]
    assert main([*argv, "--confirm-timeout", "0.5"]) == 1


# -- over LCM: the bot drives the squares on its own bus ---------------------------------------


@pytest.fixture
def bot_on_lcm(lcm_url: str) -> Iterator[SimNode]:
    from bot.node import SimNodeConfig, start_sim_thread

    sim = SimConfig(lidar_enabled=False)
    node, thread, stop = start_sim_thread(
        SimNodeConfig(world="empty", speed=20.0, lcm_url=lcm_url, duration_s=900.0, sim=sim)
    )
    yield node
    stop.set()
    thread.join(timeout=10)
    node.bus.stop()


def test_cli_drives_a_bot_over_lcm_and_applies(bot_on_lcm: SimNode, lcm_url: str) -> None:
    argv = ["calibrate", "--bot-url", lcm_url, "--truth-from-lcm", "--runs", "1", "--apply"]
    assert main(argv) == 0
    cfg = bot_on_lcm.bot.onboard.odometry.config
    c_l, c_r, track = sim_truth(bot_on_lcm.bot.config.plant)
    assert cfg.c_left / cfg.c_right == pytest.approx(c_l / c_r, abs=5e-4)
    assert cfg.track_m == pytest.approx(track, rel=1e-2)
    assert cfg.gyrodometry  # restored after the wheels-only runs
    assert bot_on_lcm.bot.collisions == 0


def test_real_bot_procedure_asks_for_placement_and_measurements(
    bot_on_lcm: SimNode, lcm_url: str
) -> None:
    from bot.calibration.node import BusSquareDriver
    from bot.calibration.procedure import measure_runs, relative_xy

    bot = bot_on_lcm.bot
    prompts: list[str] = []
    start: list[Pose2D] = []

    def user(prompt: str) -> str:
        """Marks where the robot stands, then measures with a 'tape' (the sim's truth)."""
        prompts.append(prompt)
        if "start mark" in prompt:
            start.append(bot.true_pose)
            return ""
        if "again" not in prompt:
            return "about a metre"  # refused, asked again
        x, y = relative_xy(start[-1], bot.true_pose)
        return f"{x:.4f}, {y:.4f}"

    bus = Bus(lcm_url)
    try:
        runs = measure_runs(BusSquareDriver(bus), runs=1, side_m=1.0, ask=user)
    finally:
        bus.stop()
    assert [r.direction for r in runs] == ["cw", "ccw"]
    assert sum("start mark" in p for p in prompts) == 2
    assert sum("again" in p for p in prompts) == 2
    result = calibrate(runs)
    c_l, c_r, track = sim_truth(bot.config.plant)
    assert result.c_left / result.c_right == pytest.approx(c_l / c_r, abs=5e-4)
    assert result.track_m == pytest.approx(track, rel=1e-2)


@pytest.mark.parametrize("text", ["", "1", "1 2 3", "x 1", "nan 1", "1 inf"])
def test_measured_position_must_be_two_finite_numbers(text: str) -> None:
    from bot.calibration.procedure import parse_xy

    with pytest.raises(CalibrationError):
        parse_xy(text)
    assert parse_xy(" -0.061, 0.0478 ") == (-0.061, 0.0478)
    assert parse_xy("0.1 0.2") == (0.1, 0.2)


class ScriptedDriver:
    """A `SquareDriver` without a bus: squares whose ends are given, one of them failing."""

    def __init__(self, fail_on_square: int) -> None:
        self.fail_on_square = fail_on_square
        self.squares = 0
        self.gyrodometry_calls: list[bool] = []

    def settings(self) -> OdometryStatus:
        return OdometryStatus(0.0, True, False, 0, 0.0, True, 1.0, 1.0, 0.08, 0.01)

    def set_gyrodometry(self, enabled: bool) -> None:
        self.gyrodometry_calls.append(enabled)

    def truth(self) -> Pose2D:
        return Pose2D(0.01 * self.squares, 0.0, 0.0)

    def square(self, direction: Direction, side_m: float) -> tuple[Pose2D, Pose2D]:
        self.squares += 1
        if self.squares == self.fail_on_square:
            raise CalibrationError("the bot aborted a motion")
        return Pose2D(1.0, 2.0, math.pi / 2), Pose2D(1.0, 2.05, math.pi / 2)


def test_procedure_restores_gyrodometry_when_a_run_fails() -> None:
    from bot.calibration.procedure import measure_runs

    driver = ScriptedDriver(fail_on_square=3)
    with pytest.raises(CalibrationError, match="aborted"):
        measure_runs(driver, runs=2, side_m=1.0, ask=None)
    assert driver.gyrodometry_calls == [False, True]


def test_procedure_takes_ends_in_the_start_frame() -> None:
    from bot.calibration.procedure import measure_runs

    driver = ScriptedDriver(fail_on_square=0)
    runs = measure_runs(driver, runs=1, side_m=1.0, ask=None)
    assert [r.direction for r in runs] == ["cw", "ccw"]
    # odometry moved 5 cm along map +y while heading +y: 5 cm forward in the start frame
    assert (runs[0].odometry_x_m, runs[0].odometry_y_m) == pytest.approx((0.05, 0.0))
    # truth moved 1 cm along +x while heading 0 (truth() is read before and after the square)
    assert (runs[0].true_x_m, runs[0].true_y_m) == pytest.approx((0.01, 0.0))
    assert driver.gyrodometry_calls == [False, True]
