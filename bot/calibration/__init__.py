"""UMBmark odometry calibration (c_L, c_R, track) of a MaeBot, fake or real.

- `bot.calibration.umbmark`: the maths (Borenstein & Feng 1996): runs in, factors out.
- `bot.calibration.sim`: the runs driven on an in-process `FakeBot` (ground truth as the tape).
- `bot.calibration.procedure`: the runs driven on a bot through a `SquareDriver`, the true ends
  typed in by the user or read from the sim's ground truth.
- `bot.calibration.node`: the LCM adapter, a `SquareDriver` on the bus (MOTION_CMD,
  MBOT_ODOMETRY, ODOMETRY_CONFIG / ODOMETRY_STATUS, TRUE_POSE).
- `bot.calibration.cli`: `botlab calibrate`.
"""
