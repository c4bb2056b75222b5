"""The lockstep runner: the sim and the nodes stepped together on sim time, in one process."""

from __future__ import annotations

import time

import pytest

from bot.node import SimNodeConfig
from bot.sim.fakebot import SimConfig
from botlab.clock import SimClock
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
