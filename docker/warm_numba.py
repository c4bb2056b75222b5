"""Fill numba's cache for the image: each kernel compiled at first use, called once as it runs.

SLAM's kernels are built ahead of time (server/slam/aot.py); the fake bot's ray caster, the
planner's searches and C-space, and the explorer's reachability are numba JIT kernels with
`cache=True`, which would otherwise be compiled at every first start of a container (half a
minute of CPU on two cores, during which the planner misses goals). The Dockerfile runs this
as the image's user into NUMBA_CACHE_DIR. numba keys its cache by the source file's time and
size and by the CPU, so on another CPU the kernels compile again, once per container.
`docker/check.py` runs it again with NUMBA_DEBUG_CACHE=1 to check that nothing compiles.
"""

from __future__ import annotations

import numpy as np

from bot.sim.fakebot import FakeBot
from bot.world import load_world
from server.exploration.frontier import _bfs_steps  # the explorer's only kernel
from server.planning.config import PlannerConfig
from server.planning.node import warm_up as warm_up_planner


def main() -> int:
    FakeBot(load_world("maze"), seed=0).lidar.warm_up()
    warm_up_planner(PlannerConfig())
    _bfs_steps(np.ones((4, 4), dtype=bool), 0, 0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
