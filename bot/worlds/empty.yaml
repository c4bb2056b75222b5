# Empty floor 14.0 m square; the map edge (solid) is out of LIDAR range at the start
# start_pose [x m, y m, theta rad] is BotLab's; ROS ignores it.
image: empty.pgm
resolution: 0.05
origin:
- -7.0
- -7.0
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
start_pose:
- 0.0
- 0.0
- 0.0
