"""The lockstep runner: the sim and the nodes stepped together on sim time, in one process."""

from __future__ import annotations

import time

import pytest

from bot.node import SimNodeConfig
from bot.sim.fakebot import SimConfig
from botlab.channels import GUIDANCE_STATUS
from botlab.clock import SimClock
from lcmtypes import guidance_status_t
from server.guidance.node import GuidanceNode
from server.lockstep import Lockstep

QUIET = SimNodeConfig(world="square", sim=SimConfig(lidar_enabled=False))


def test_unknown_nodes_and_a_negative_speed_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown nodes"):
        Lockstep(QUIET, ("guidance", "teleporter"))
    with pytest.raises(ValueError, match="max_speed"):
        Lockstep(QUIET, ("guidance",), max_speed=-1.0)


def test_the_nodes_run_on_the_sim_s_clock_one_step_at_a_time() -> None:
    stack = Lockstep(QUIET, ("guidance",))
    try:
        node = stack.node("guidance")
        assert isinstance(node, GuidanceNode) and isinstance(node.time_source, SimClock)
        t0 = stack.t
        assert not stack.run_for(0.2, lambda: False)
        assert stack.steps == 10 and stack.t == pytest.approx(t0 + 0.2)
        assert node.time_source.now_s() == stack.t, "the node's clock is the sim's, this step"
        assert stack.run_for(10.0, lambda: stack.steps == 12), "until() ends the run"
    finally:
        stack.close()


def test_max_speed_paces_it_for_a_person_watching() -> None:
    stack = Lockstep(QUIET, ("guidance",), max_speed=2.0)
    try:
        stack.step()  # the pacing starts here
        wall0 = time.monotonic()
        stack.run_for(0.6)
        assert time.monotonic() - wall0 >= 0.6 / 2.0 - 0.02
    finally:
        stack.close()


def test_guidance_ticks_and_reports_at_its_rates_from_the_first_step() -> None:
    """The sim's clock starts at its epoch (1.7e9 s) with the first SIM_CLOCK, after the first
    step's odometry: a stamp taken before it must not look like 1.7e9 s of silence (which
    pushed the node's clock to 3.4e9 s and held its ticks and GUIDANCE_STATUS there)."""
    stack = Lockstep(QUIET, ("guidance",))
    statuses: list[guidance_status_t] = []
    stack.bus.subscribe(GUIDANCE_STATUS, guidance_status_t, statuses.append)
    try:
        node = stack.node("guidance")
        assert isinstance(node, GuidanceNode)
        stack.run_for(2.0)
        stamps_s = [s.utime * 1e-6 for s in statuses]
        assert node.counters.ticks >= 38, "20 Hz for 2 s"
        assert len(statuses) >= 19, "10 Hz for 2 s"
        assert all(abs(t_s - stack.t) <= 2.0 for t_s in stamps_s), "stamped on the sim's clock"
    finally:
        stack.close()
