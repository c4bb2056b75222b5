"""The monitor: what the bus says went wrong, as alerts in the one model
(`server.model.alerts`).

Fed by the intake (on the bus's thread) and by its own ticker (about once a second):

- DIAGNOSTICS reports (SLAM's poor matches, relocalisation, being lost; the recorder's disk):
  one alert per `source:name`, a rise of `occurrences` a new occurrence, OK clears it;
- collisions: the sim's wall-contact count (SIM_STATUS); on a real bot, stalled wheels (a duty
  well above zero and no wheel speed for a while: a bump, a wall, a jammed wheel), from
  WHEEL_TELEMETRY or, on a stock MBot, MBOT_MOTOR_PWM with MBOT_MOTOR_VEL;
- the planner's refused or adjusted goals, in plain words (an exploration's refused frontier
  goals are routine: information only);
- guidance stopped for want of a fresh pose;
- stale poses (no SLAM_POSE / MBOT_ODOMETRY for `stale_pose_s` after they came, on the
  station's clock: sim seconds under `--sim-time`), from the ticker;
- a low or critical battery (MBOT_ANALOG_IN, levels with hysteresis: `server.model.battery`);
- messages dropped per channel (malformed or failed), from the ticker, with the last reason.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from botlab.bus import ChannelStats
from botlab.clock import WALL, Clock
from botlab.codes import DiagnosticLevel, GuidanceState, PlanCode
from botlab.messages import (
    Diagnostic,
    GuidanceStatus,
    MotorPwm,
    MotorVelocities,
    PlannerStatus,
    SimStatus,
    WheelTelemetry,
)
from server.model.alerts import AlertLevel, UnknownAlertError
from server.model.battery import BatteryConfig, BatteryLevel, BatteryReadout
from server.station.state import GroundState
from server.station.ticker import run_every
from server.wire.dispatch import ClientHandlers
from server.wire.protocol import AckAlertMessage

ALERT_LEVELS = {
    DiagnosticLevel.WARN: AlertLevel.WARNING,
    DiagnosticLevel.ERROR: AlertLevel.ERROR,
    DiagnosticLevel.STALE: AlertLevel.WARNING,
}
STALE_POSE_CHANNELS = {"slam": "SLAM_POSE", "odometry": "MBOT_ODOMETRY"}
STALE_POSE_HINTS = {"slam": "is the slam node running?", "odometry": "is the bot up?"}
WHEELS = ("left", "right")


@dataclass(frozen=True)
class MonitorConfig:
    """When the monitor raises an alert.

    Attributes:
        stale_pose_s: A pose source silent this long after it came is stale, s.
        stall_duty: A wheel driven with at least this duty (magnitude) ...
        stall_speed_m_s: ... that turns slower than this (WHEEL_TELEMETRY), m/s, ...
        stall_speed_rad_s: ... or this (MBOT_MOTOR_VEL, stock MBot), rad/s, ...
        stall_s: ... for this long (bot clock) is stalled, s.
        tick_s: Period of the ticker, s.
    """

    stale_pose_s: float = 2.0
    stall_duty: float = 0.25
    stall_speed_m_s: float = 0.02
    stall_speed_rad_s: float = 0.6
    stall_s: float = 0.5
    tick_s: float = 1.0


class StallDetector:
    """Stalled wheels from (time, duty, turning) samples; pure (bot-clock times in)."""

    def __init__(self, duty: float, hold_s: float) -> None:
        self.duty, self.hold_s = duty, hold_s
        self._since: list[float | None] = [None, None]
        self._duty = [0.0, 0.0]

    def update(self, t: float, duty: tuple[float, float], turning: tuple[bool, bool]) -> bool:
        """Feed one sample; True while at least one wheel is stalled."""
        for i in (0, 1):
            pushing = abs(duty[i]) >= self.duty and not turning[i]
            since = self._since[i]
            if not pushing:
                self._since[i] = None
            elif since is None or t < since:  # a new push, or the bot's clock restarted
                self._since[i] = t
            self._duty[i] = duty[i]
        return bool(self.stalled(t))

    def stalled(self, t: float) -> list[tuple[str, float, float]]:
        """(wheel, duty, seconds) of each wheel stalled at `t`."""
        out = []
        for i, since in enumerate(self._since):
            if since is not None and t - since >= self.hold_s:
                out.append((WHEELS[i], self._duty[i], t - since))
        return out


class Monitor:
    """Turns what the bus reports into alerts on the state's board.

    Args:
        state: The store whose alert board it writes (and whose status it reads).
        channel_stats: The bus's live per-channel counters (`Bus.stats`).
        config: Thresholds.
        clock: The station's monotonic clock (arrival times of poses): the wall's, or the
            sim's under `--sim-time` (`server.core.clock`); nothing is timed before it
            started. A test steps its own.
    """

    def __init__(
        self,
        state: GroundState,
        channel_stats: Mapping[str, ChannelStats],
        config: MonitorConfig | None = None,
        clock: Clock = WALL,
    ) -> None:
        self.state, self.channel_stats = state, channel_stats
        self.config = config or MonitorConfig()
        self.clock = clock
        self._occurrences: dict[str, int] = {}
        self._collisions: int | None = None
        self._pose_seen: dict[str, float] = {}
        self._dropped_seen: dict[str, int] = {}
        c = self.config
        self._stalls = StallDetector(c.stall_duty, c.stall_s)
        self._native_wheels = False
        self._pwm: MotorPwm | None = None
        self._battery_level: BatteryLevel | None = None

    def register_handlers(self, handlers: ClientHandlers) -> None:
        """The websocket's ack_alert message: the operator has seen an alert."""
        handlers.register(AckAlertMessage, self._acknowledge)

    def _acknowledge(self, message: AckAlertMessage) -> None:
        try:
            self.state.acknowledge_alert(message.key)
        except KeyError:
            raise UnknownAlertError(f"no alert {message.key!r}") from None

    # -- the bus thread ------------------------------------------------------------------------

    def on_diagnostic(self, report: Diagnostic) -> None:
        """A DIAGNOSTICS report: an alert per `source:name`, cleared by OK."""
        key = f"{report.source}:{report.name}"
        if report.level == DiagnosticLevel.OK:
            self.state.clear_alert(key, f"over: {report.message}")
            return
        seen = self._occurrences.get(key)
        self._occurrences[key] = report.occurrences
        detail = "\n".join(f"{k}: {_figure(v)}" for k, v in report.figures().items())
        self.state.raise_alert(
            key,
            ALERT_LEVELS[report.level],
            report.source,
            report.message,
            detail=detail,
            repeat=seen is None or report.occurrences > seen,
        )

    def on_sim(self, status: SimStatus) -> None:
        """The sim's wall contacts: each rise is an occurrence."""
        total, last = status.collisions, self._collisions
        self._collisions = total
        if last is None or total < last:  # the first report, or a restarted sim
            if total > 0 and last is None:
                self._collision(total, total)
            return
        if total > last:
            self._collision(total, total - last)

    def _collision(self, total: int, new: int) -> None:
        self.state.raise_alert(
            "bot:collision",
            AlertLevel.WARNING,
            "sim",
            f"wall contact: {new} new, {total} since the sim started",
        )

    def on_wheels(self, sample: WheelTelemetry) -> None:
        """WHEEL_TELEMETRY (the BotLab firmware): duty against the measured wheel speed."""
        self._native_wheels = True
        slow = self.config.stall_speed_m_s
        turning = (abs(sample.measured_m_s[0]) >= slow, abs(sample.measured_m_s[1]) >= slow)
        self._stall_sample(sample.t, sample.duty, turning)

    def on_motor_pwm(self, pwm: MotorPwm) -> None:
        self._pwm = pwm

    def on_motor_velocities(self, vel: MotorVelocities) -> None:
        """MBOT_MOTOR_VEL with the last MBOT_MOTOR_PWM: a stock MBot's wheels (when no
        WHEEL_TELEMETRY comes; signs do not matter here)."""
        pwm = self._pwm
        if self._native_wheels or pwm is None:
            return
        slow = self.config.stall_speed_rad_s
        turning = (abs(vel.left_rad_s) >= slow, abs(vel.right_rad_s) >= slow)
        self._stall_sample(vel.t, (pwm.left, pwm.right), turning)

    def _stall_sample(
        self, t: float, duty: tuple[float, float], turning: tuple[bool, bool]
    ) -> None:
        if not self._stalls.update(t, duty, turning):
            self.state.clear_alert("bot:stall", "over: the wheels turn again")
            return
        stalled = self._stalls.stalled(t)
        what = " and ".join(
            f"{wheel} wheel (duty {d:+.2f}) for {s:.1f} s" for wheel, d, s in stalled
        )
        self.state.raise_alert(
            "bot:stall",
            AlertLevel.WARNING,
            "bot",
            f"stalled: the motors push but the {what} does not turn (a bump, a wall or a "
            "jammed wheel)",
            repeat=False,
        )

    def on_battery(self, readout: BatteryReadout, config: BatteryConfig) -> None:
        """The battery's level: "low" a warning, "critical" an error, back to "ok" (or
        "absent": no pack, USB power) clears it (raised or cleared only when the level changes:
        the levels have hysteresis)."""
        level, before = readout.level, self._battery_level
        self._battery_level = level
        if level == before:
            return
        at = f"{readout.volts:.2f} V (about {readout.percent_estimate:.0f} %)"
        if level == "absent":  # USB power: nothing to charge, nothing to warn of
            self.state.clear_alert("bot:battery", f"no battery: {readout.volts:.2f} V (USB power)")
        elif level == "ok":
            self.state.clear_alert("bot:battery", f"over: the battery is at {at}")
        elif level == "low":
            self.state.raise_alert(
                "bot:battery",
                AlertLevel.WARNING,
                "bot",
                f"battery low: {at}, below {config.warn_below_v:.1f} V: charge it soon",
                repeat=False,
            )
        else:
            self.state.raise_alert(
                "bot:battery",
                AlertLevel.ERROR,
                "bot",
                f"battery critical: {at}, below {config.error_below_v:.1f} V: stop and charge "
                "it (a Li-ion pack run lower is damaged)",
                repeat=False,
            )

    def on_planner(self, status: PlannerStatus) -> None:
        """The planner's answer, in plain words (refused: a warning; moved: information)."""
        goal = status.goal
        at = f"({goal.x:.2f}, {goal.y:.2f}) m"
        exploring = self._exploring()
        if status.result in (PlanCode.NO_PATH, PlanCode.GOAL_OUTSIDE_MAP):
            if status.result == PlanCode.GOAL_OUTSIDE_MAP:
                text = f"the goal {at} is outside the map"
            else:
                text = f"no path to the goal {at}: {status.message or 'none found'}"
            level = AlertLevel.WARNING
            if exploring:
                text = f"the explorer's frontier goal was refused ({text}); it picks another"
                level = AlertLevel.INFO
            self.state.raise_alert("planner:goal", level, "planner", text)
        elif status.result == PlanCode.GOAL_ADJUSTED and not exploring:
            asked = self.state.current_goal()
            moved = (
                ""
                if asked is None or not math.isfinite(asked.x)
                else f" {math.hypot(asked.x - goal.x, asked.y - goal.y):.2f} m"
            )
            self.state.raise_alert(
                "planner:goal",
                AlertLevel.INFO,
                "planner",
                f"the goal was in or too close to a wall: moved{moved} to the nearest free "
                f"cell {at}",
            )
        elif status.result == PlanCode.PLANNED:
            self.state.clear_alert("planner:goal")

    def on_guidance(self, status: GuidanceStatus) -> None:
        """Guidance stopped for want of a fresh pose (its stale-pose stop)."""
        if status.state == GuidanceState.WAITING_POSE:
            self.state.raise_alert(
                "guidance:pose",
                AlertLevel.WARNING,
                "guidance",
                f"guidance holds the robot: {status.message or 'no fresh pose'}",
                repeat=False,
            )
        else:
            self.state.clear_alert("guidance:pose", "over: guidance has a fresh pose again")

    def on_pose(self, source: str) -> None:
        """A pose of `source` arrived now (not counted before the clock runs: a sim's clock
        jumps from zero to the sim's time at its first stamp)."""
        if self.clock.started:
            self._pose_seen[source] = self.clock.now_s()

    def _exploring(self) -> bool:
        mission = self.state.status.mission
        return mission is not None and mission.kind == "explore" and mission.state == "active"

    # -- the ticker ----------------------------------------------------------------------------

    def tick(self) -> None:
        """Stale poses and dropped messages (about once a second)."""
        self._check_poses()
        self._check_drops()

    def _check_poses(self) -> None:
        if not self.clock.started:
            return
        now = self.clock.now_s()
        replay = self.state.status.replay
        for source, seen in list(self._pose_seen.items()):
            if source not in STALE_POSE_CHANNELS:
                continue
            key = f"pose:{source}"
            silent_s = now - seen
            if silent_s >= self.config.stale_pose_s and not replay:
                channel, hint = STALE_POSE_CHANNELS[source], STALE_POSE_HINTS[source]
                self.state.raise_alert(
                    key,
                    AlertLevel.WARNING,
                    "server",
                    f"stale pose: no {channel} for {silent_s:.0f} s ({hint})",
                    repeat=False,
                )
            else:
                self.state.clear_alert(key, f"over: {STALE_POSE_CHANNELS[source]} is live again")

    def _check_drops(self) -> None:
        for name, stats in list(self.channel_stats.items()):
            count = stats.dropped
            if count > self._dropped_seen.get(name, 0):
                new = count - self._dropped_seen.get(name, 0)
                self.state.raise_alert(
                    f"lcm:{name}",
                    AlertLevel.WARNING,
                    "lcm",
                    f"{new} message{'s' if new != 1 else ''} dropped on {name} ({count} in all;"
                    f" last: {stats.last_error or 'unknown'})",
                )
            self._dropped_seen[name] = count

    async def run_ticker(self) -> None:
        """`tick` every `tick_s` forever (cancel the task to stop)."""
        await run_every(self.config.tick_s, self.tick, self.state, "server:monitor", "monitor")


def _figure(value: float) -> str:
    return f"{value:.0f}" if value.is_integer() else f"{value:.3g}"
