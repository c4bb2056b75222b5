"""The PID and calibration workbench: step runs, metrics, a tuning assistant, calibration data.

Pure modules (numpy / scipy in, dataclasses out; no LCM, no wall clock):
- `server.workbench.metrics`: step metrics (rise time, overshoot, settling, steady-state error)
  and the motion tests' drift and turn error.
- `server.workbench.runs`: a run's record (telemetry and poses), CSV export, the run store.
- `server.workbench.tuning`: first-order-plus-dead-time identification of a wheel, gains from a
  named tuning rule, the closed-loop prediction with `bot.pid.WheelPid`.
- `server.workbench.calibration`: UMBmark panel data (end-point scatter, ε_θ table, factors),
  gyro bias with its uncertainty, the gyrodometry threshold procedure.

The adapter at the edge: `server.workbench.node` runs the procedures over the bus.
"""
