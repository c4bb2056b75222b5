"""Wheel-speed PID with feed-forward trim, per wheel (the seed's design).

duty = trim · setpoint + kp · e + ki · ∫e dt + kd · de/dt,   e = setpoint − measured (m/s),

clipped to [−1, 1]. Anti-windup: the integral term ki·∫e is clamped to ±integral_limit (duty), and
the integral stops growing while the output is saturated in the direction of the error. A zero
setpoint brakes the wheel under PID until it is slower than `stop_speed_m_s`, then gives duty 0
and resets the integral and derivative state. Gains can change at any time;
the integral term is kept in duty units, so a new ki does not make the output jump.
"""

from __future__ import annotations

from botlab.messages import WheelGains

STOP_SPEED_M_S = 0.02
"""With a zero setpoint, below this measured speed the motor is let go, m/s."""


class WheelPid:
    """One wheel's speed loop; call `update` at the control rate."""

    def __init__(self, gains: WheelGains, stop_speed_m_s: float = STOP_SPEED_M_S) -> None:
        self.gains = gains
        self.stop_speed_m_s = stop_speed_m_s
        self.integral_duty = 0.0
        self._last_error: float | None = None

    def reset(self) -> None:
        """Forget the integral and derivative state."""
        self.integral_duty = 0.0
        self._last_error = None

    def update(self, setpoint_m_s: float, measured_m_s: float, dt_s: float) -> float:
        """Duty (−1 … 1) for this tick.

        Args:
            setpoint_m_s: Wanted wheel ground speed, m/s, forward positive.
            measured_m_s: Wheel speed from the encoders, m/s.
            dt_s: Time since the previous update, s (> 0).
        """
        g = self.gains
        if setpoint_m_s == 0.0 and abs(measured_m_s) < self.stop_speed_m_s:
            self.reset()
            return 0.0
        error = setpoint_m_s - measured_m_s
        derivative = 0.0
        if self._last_error is not None and dt_s > 0:
            derivative = (error - self._last_error) / dt_s
        self._last_error = error
        unsaturated = g.trim * setpoint_m_s + g.kp * error + self.integral_duty + g.kd * derivative
        saturated_with_error = (unsaturated >= 1.0 and error > 0) or (
            unsaturated <= -1.0 and error < 0
        )
        if not saturated_with_error and dt_s > 0:
            limit = abs(g.integral_limit)
            self.integral_duty = min(limit, max(-limit, self.integral_duty + g.ki * error * dt_s))
        duty = g.trim * setpoint_m_s + g.kp * error + self.integral_duty + g.kd * derivative
        return min(1.0, max(-1.0, duty))
