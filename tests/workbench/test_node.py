"""The workbench's procedures over LCM against the fake bot (in process, on a thread).

The fake bot runs at 4× real time in the empty world without LIDAR: the runs follow the bot's
clock, and the re-sends that beat the 0.5 s watchdog must keep up on a loaded machine.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from bot.node import SimNode, SimNodeConfig, start_sim_thread
from bot.sim import FakeBot
from bot.sim.fakebot import SimConfig
from bot.world import load_world
from botlab import channels as ch
from botlab import codec
from botlab.bus import Bus
from botlab.messages import MotorVelocities, OdometryCalibration, PidGains
from server.workbench.metrics import SEED_DRIFT_TOLERANCE_M
from server.workbench.node import Workbench, WorkbenchConfig, WorkbenchError
from server.workbench.runs import MotionSpec, Run, StepSpec, wheel_traces

SPEED = 4.0
SEED = 4
DT = 0.02


def start(url: str) -> tuple[SimNode, threading.Thread, threading.Event]:
    return start_sim_thread(
        SimNodeConfig(
            world="empty", speed=SPEED, lcm_url=url, seed=SEED, sim=SimConfig(lidar_enabled=False)
        )
    )


@pytest.fixture(scope="module")
def sim(module_lcm_url: str) -> Iterator[tuple[SimNode, Workbench]]:
    url = module_lcm_url
    node, thread, stop = start(url)
    bus = Bus(url)
    bench = Workbench(bus)
    bench.wait_for_bot()
    yield node, bench
    stop.set()
    thread.join(timeout=5)
    bus.stop()


def wire_speed(v_m_s: float) -> float:
    """A wheel speed as the bot gets it through MBOT_MOTOR_VEL_CMD (float32 rad/s, 16 mm)."""
    return float(np.float32(v_m_s / 0.016)) * (0.5 * 0.032)


def wait_until_still(bench: Workbench) -> None:
    for _ in range(500):
        if max(abs(v) for v in bench.wait_for_bot().measured_m_s) < 0.01:
            return
    raise AssertionError("the bot did not come to rest")


def test_a_step_over_the_bus_is_the_true_step_sample_for_sample(lcm_url: str) -> None:
    _, thread, stop = start(lcm_url)
    bus = Bus(lcm_url)
    try:
        run = Workbench(bus).step(StepSpec("both", 0.3, hold_s=1.2, rest_s=0.4))
    finally:
        stop.set()
        thread.join(timeout=5)
        bus.stop()
    assert run.outcome == "done", run.note
    step = run.t_s >= 0.0
    sp = run.left.setpoint_m_s
    assert np.all(sp[~step] == 0.0)
    held = step & (run.t_s < run.end_time_s)
    np.testing.assert_allclose(sp[held], 0.3, rtol=1e-6)  # no ramp: 0.3 from the first sample
    # held at least as asked (on the bot's clock), past the 0.5 s watchdog: the re-sends worked
    assert run.end_time_s >= 1.2 - 1e-6
    assert_same_as_in_process(run, held, 0.3)


def assert_same_as_in_process(run: Run, held: np.ndarray, speed: float) -> None:
    """The same step on a fresh in-process bot (deterministic wheels) gives the same response."""
    bot = FakeBot(load_world("empty"), seed=SEED, config=SimConfig(lidar_enabled=False))
    samples = []
    for _ in range(int(np.count_nonzero(held))):
        bot.command_wheel_speeds(wire_speed(speed), wire_speed(speed))
        samples += bot.advance(DT).telemetry
    _, left, right = wheel_traces(samples, 0.0)
    # (float32 on the wire; one encoder count more or less would be 5 mm/s)
    np.testing.assert_allclose(run.left.measured_m_s[held], left.measured_m_s, atol=1e-5)
    np.testing.assert_allclose(run.right.duty[held], right.duty, atol=1e-5)


def test_step_metrics_of_the_fake_bot_with_its_default_gains(
    sim: tuple[SimNode, Workbench],
) -> None:
    _, bench = sim
    run = bench.step(StepSpec("left", 0.25, hold_s=1.5, rest_s=0.6))
    assert run.outcome == "done", run.note
    assert np.all(run.right.setpoint_m_s == 0.0)
    metrics = bench.metrics(run)
    assert [w.wheel for w in metrics.wheels] == ["left"]
    up, down = metrics.wheels[0].step, metrics.wheels[0].step_down
    assert up is not None and down is not None
    # kp 0.8, ki 12, trim 1.6 on τ 80 ms: quick, with the integral's overshoot
    assert 0.04 < (up.rise_time_s or 0) < 0.12
    assert 10.0 < up.overshoot_pct < 40.0
    assert up.settling_time_s is not None and 0.2 < up.settling_time_s < 1.0
    assert abs(up.steady_state_error) < 0.005
    assert down.final == pytest.approx(0.0, abs=0.005)
    assert bench.store.get(run.id) is run


def test_forward_and_turn_tests_are_judged_by_ground_truth(sim: tuple[SimNode, Workbench]) -> None:
    _, bench = sim
    forward = bench.motion_test(MotionSpec("forward", 1.0))
    assert forward.outcome == "done"
    assert forward.pose_trace("truth") is not None and forward.pose_trace("odometry") is not None
    drift = bench.metrics(forward).drift
    assert drift is not None and drift.source == "truth"
    assert drift.distance_m == pytest.approx(1.0, abs=0.06)
    assert abs(drift.lateral_end_m) <= SEED_DRIFT_TOLERANCE_M  # the seed's ±6 cm
    turn = bench.motion_test(MotionSpec("turn", math.pi / 2))
    error = bench.metrics(turn).turn
    assert error is not None
    # the odometry's track (80 mm) is narrower than the true one (82.5 mm): truly under-turned
    assert -0.08 < error.error_rad < 0.0
    assert bench.store.previous(turn.id) is None
    again = bench.motion_test(MotionSpec("turn", math.pi / 2))
    previous = bench.store.previous(again.id)
    assert previous is not None and previous.id == turn.id


def test_proposed_gains_measure_as_predicted(sim: tuple[SimNode, Workbench]) -> None:
    """Identify, apply the proposal, step: the measured response follows the prediction.

    Tolerance: RMS(measured − predicted) ≤ 5 mm/s over the 1.5 s after a 0.3 m/s step (1.7 %
    of it): the measured speed itself is noisy by about 2.5 mm/s RMS (about one encoder count
    per tick, filtered), which the noise-free prediction cannot follow; the model's own error
    adds 1–2 mm/s (`bench/workbench.py`: 2.3–2.9 mm/s median, 4.9 worst, over motors of their
    own). Delay time (to 50 %) within one control period, overshoot within 4 points, final
    value within 3 mm/s. The 10–90 % rise time is not compared: over the deadband the PI
    reaches about 90 % fast and creeps on, so it jumps between 0.07 and 0.2 s for responses a
    few mm/s apart.
    """
    _, bench = sim
    before = bench.gains
    assert before is not None
    run, proposal = bench.identify(setpoint_m_s=0.3)
    assert run.outcome == "done" and run.kind == "identify"
    plant = SimConfig().plant
    assert proposal.models[0].gain_m_s == pytest.approx(40 * 0.016 / 0.94, rel=0.03)
    assert proposal.models[1].deadband == pytest.approx(plant.deadband_right, abs=0.01)
    current = bench.step(StepSpec("both", 0.3, hold_s=1.5, rest_s=0.3))
    try:
        shown = bench.apply_gains(proposal.gains)
        assert shown.left.kp == pytest.approx(proposal.gains.left.kp, rel=1e-5)
        tuned = bench.step(StepSpec("both", 0.3, hold_s=1.5, rest_s=0.3))
    finally:
        bench.apply_gains(PidGains(before.left, before.right))
    for i, name in enumerate(("left", "right")):
        predicted = proposal.predicted_proposed[i]
        window = (tuned.t_s >= 0) & (tuned.t_s <= 1.5)
        measured = tuned.wheel(name).measured_m_s[window]  # type: ignore[arg-type]
        model = np.interp(tuned.t_s[window], predicted.t_s, predicted.measured_m_s)
        assert float(np.sqrt(np.mean((measured - model) ** 2))) <= 0.005
        got = bench.metrics(tuned).wheels[i].step
        want = predicted.metrics
        assert got is not None and want is not None
        assert got.delay_time_s == pytest.approx(want.delay_time_s, abs=DT)
        assert got.overshoot_pct == pytest.approx(want.overshoot_pct, abs=4.0)
        assert got.final == pytest.approx(want.final, abs=0.003)
        # and the proposal beats the defaults, measured
        old = bench.metrics(current).wheels[i].step
        assert old is not None and old.settling_time_s is not None
        assert got.settling_time_s is not None and got.settling_time_s < old.settling_time_s
        assert got.overshoot_pct < old.overshoot_pct


def test_gyro_bias_at_rest_matches_the_sims_bias(sim: tuple[SimNode, Workbench]) -> None:
    node, bench = sim
    est = bench.measure_gyro_bias(4.0)
    true_bias = node.bot.imu.bias_rad_s
    assert est.samples >= 150
    assert est.mean_rad_s == pytest.approx(true_bias, abs=max(3 * est.stderr_rad_s, 1e-3))
    assert est.ci95_rad_s > 0 and est.std_rad_s == pytest.approx(0.004, rel=0.3)
    assert est.onboard_difference_rad_s is not None
    assert abs(est.onboard_difference_rad_s) < 2e-3


def test_gyro_threshold_procedure_restores_gyrodometry(sim: tuple[SimNode, Workbench]) -> None:
    _, bench = sim
    report = bench.gyro_threshold_procedure(
        (MotionSpec("turn", math.pi / 2), MotionSpec("turn", -math.pi / 2))
    )
    assert report.moving_samples >= 50
    assert report.proposed_threshold_rad == pytest.approx(1.5 * report.p999_rad)
    # no slip at these speeds: the seed's 0.01 rad sits above nearly every disagreement
    assert report.switch_share_current < 0.05
    status = bench.odometry_status
    assert status is not None and status.gyrodometry_enabled
    shown = bench.configure_odometry(
        OdometryCalibration(gyro_threshold_rad=report.proposed_threshold_rad)
    )
    assert shown.gyro_threshold_rad == pytest.approx(report.proposed_threshold_rad, rel=1e-5)
    bench.configure_odometry(OdometryCalibration(gyro_threshold_rad=0.01))


def test_a_setpoint_changed_under_the_run_interrupts_it(sim: tuple[SimNode, Workbench]) -> None:
    _, bench = sim
    other = Bus(bench.bus.url)

    def teleop() -> None:
        time.sleep(0.4 / SPEED)
        for _ in range(5):
            other.send(ch.MBOT_MOTOR_VEL_CMD, codec.MOTOR_VELOCITIES, MotorVelocities(0, 5, -5))
            time.sleep(0.02)

    thread = threading.Thread(target=teleop)
    thread.start()
    run = bench.step(StepSpec("both", 0.2, hold_s=2.0, rest_s=0.2))
    thread.join()
    other.stop()
    assert run.outcome == "interrupted"
    assert "setpoints changed" in run.note
    wait_until_still(bench)
    again = bench.step(StepSpec("both", 0.1, hold_s=0.3, rest_s=0.6))
    assert again.outcome == "done"  # the bot obeys the workbench again


def test_refusals(sim: tuple[SimNode, Workbench], lcm_url: str) -> None:
    _, bench = sim
    cancel = threading.Event()
    results: list[object] = []
    worker = threading.Thread(
        target=lambda: results.append(bench.step(StepSpec(hold_s=3.0), cancel=cancel))
    )
    worker.start()
    time.sleep(0.3)
    with pytest.raises(WorkbenchError, match="in progress"):
        bench.step(StepSpec())
    cancel.set()
    worker.join(timeout=10)
    assert results and results[0].outcome == "cancelled"  # type: ignore[attr-defined]
    silent = Bus(lcm_url)  # nobody on this bus
    try:
        with pytest.raises(WorkbenchError, match="no WHEEL_TELEMETRY"):
            Workbench(silent, WorkbenchConfig(stall_timeout_s=0.3)).step(StepSpec())
    finally:
        silent.stop()


def test_every_command_goes_through_the_given_sender(sim: tuple[SimNode, Workbench]) -> None:
    _, bench = sim
    wait_until_still(bench)
    sent: list[str] = []

    class Forward:
        def send(self, channel: str, codec: object, value: object) -> None:
            sent.append(channel)
            bench.bus.send(channel, codec, value)  # type: ignore[arg-type]

    own = Workbench(bench.bus, sender=Forward())
    run = own.step(StepSpec("right", 0.2, hold_s=0.8, rest_s=0.2))
    assert run.outcome == "done"
    assert set(sent) == {ch.MBOT_MOTOR_VEL_CMD}
    assert len(sent) >= 10  # re-sent through the hold: the watchdog never tripped


def test_a_stock_mbot_without_wheel_telemetry_still_gets_steps(lcm_url: str) -> None:
    """MBOT_MOTOR_VEL and MBOT_MOTOR_PWM stand in for WHEEL_TELEMETRY (MBot signs undone)."""
    node = SimNode(
        SimNodeConfig(
            world="empty", speed=SPEED, lcm_url=lcm_url, seed=SEED,
            sim=SimConfig(lidar_enabled=False),
        )
    )  # fmt: skip
    publish = node._publish

    def stock(channel: str, value: object) -> None:
        if channel not in (ch.WHEEL_TELEMETRY, ch.PID_GAINS, ch.MOTION_STATUS):
            publish(channel, value)

    node._publish = stock  # type: ignore[method-assign]
    stop = threading.Event()
    thread = threading.Thread(target=node.run, args=(stop,), daemon=True)
    thread.start()
    bus = Bus(lcm_url)
    try:
        bench = Workbench(bus)
        run = bench.step(StepSpec("both", 0.3, hold_s=1.0, rest_s=0.4))
    finally:
        stop.set()
        thread.join(timeout=5)
        bus.stop()
    assert not bench.native_telemetry and run.outcome == "done"
    assert np.all(np.isnan(run.left.integrator))
    # the step starts on the tick the bot's duty answers it: the same response, sample for
    # sample, as WHEEL_TELEMETRY gives (MBot signs undone)
    held = (run.t_s >= 0.0) & (run.t_s < run.end_time_s)
    assert_same_as_in_process(run, held, 0.3)
