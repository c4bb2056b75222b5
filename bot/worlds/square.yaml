# Calibration room 3.0 m square; drive the 1 m square CCW from the start
# start_pose [x m, y m, theta rad] is BotLab's; ROS ignores it.
image: square.pgm
resolution: 0.025
origin:
- -0.05
- -0.05
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
start_pose:
- 1.0
- 1.0
- 0.0
