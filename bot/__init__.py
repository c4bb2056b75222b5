"""The robot side: the simulated MaeBot (`bot.sim`), its worlds and its on-board control.

Pure modules (no LCM): `bot.world`, `bot.sim.*`, `bot.pid`, `bot.odometry`, `bot.motion`,
`bot.onboard`. Adapters: `bot.node` (LCM) and `bot.cli` (`botlab sim`).
"""
