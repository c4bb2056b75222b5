"""The simulated MaeBot: physics, sensors and their composition with the on-board control.

Pure: numpy and dataclasses in and out, time passed in (the sim clock); no LCM.
"""

from bot.sim.fakebot import FakeBot, SimConfig, SimOutput

__all__ = ["FakeBot", "SimConfig", "SimOutput"]
