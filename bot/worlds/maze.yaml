# BotLab-style maze: 10x10 cells of 0.5 m, walls 0.05 m
# start_pose [x m, y m, theta rad] is BotLab's; ROS ignores it.
image: maze.pgm
resolution: 0.025
origin:
- -0.15
- -0.15
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
start_pose:
- 0.225
- 0.225
- 0.0
