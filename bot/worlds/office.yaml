# Office floor 44 m x 34 m: corridor ring and central corridor (two loops), offices with doors
# start_pose [x m, y m, theta rad] is BotLab's; ROS ignores it.
image: office.pgm
resolution: 0.05
origin:
- 0.0
- 0.0
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
start_pose:
- 7.0
- 10.0
- 1.5708
