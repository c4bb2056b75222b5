"""The fake bot survives the packets of issue 10: absurd calibration, then motion."""

from __future__ import annotations

import math

from bot.node import SimNode, SimNodeConfig
from botlab import channels as ch
from botlab import codec
from botlab.bus import Bus
from botlab.messages import OdometryCalibration
from botlab.types import Twist2D


def test_odometry_config_of_3e38_then_motion_is_refused_and_counted() -> None:
    bus = Bus("memq://")
    node = SimNode(SimNodeConfig(world="square", speed=0.0, lcm_url="memq://"), bus)
    absurd = OdometryCalibration(c_left=3e38, c_right=1.0, track_m=0.08, t=0.0)
    bus.send(ch.ODOMETRY_CONFIG, codec.ODOMETRY_CALIBRATION, absurd)
    bus.send(ch.MBOT_VEL_CMD, codec.TWIST, Twist2D(0.3, 0.5, 0.0))
    bus.send(ch.MBOT_VEL_CMD, codec.TWIST, Twist2D(3e38, 0.0, 0.0))
    for _ in range(100):  # 2 s of sim time, driving on the good command
        out = node.step()
    assert node.dropped_counts()[ch.ODOMETRY_CONFIG] == 1
    assert node.dropped_counts()[ch.MBOT_VEL_CMD] == 1
    odometry = node.bot.onboard.odometry
    assert odometry.config.c_left <= 2.0  # the absurd factor was never applied
    pose = odometry.pose
    assert all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)) and pose.x > 0.05
    assert out is not None
