"""What the worker nodes (SLAM, planner, guidance, explorer) publish and obey, and the
diagnostics any BotLab process reports: all mirrored."""

from __future__ import annotations

import botlab.codec.geometry  # noqa: F401 - nested Pose2D fields need its codec first
from botlab.codec.core import mirror
from botlab.messages import (
    Diagnostic,
    ExplorationCommand,
    ExplorationProgress,
    ExplorationStatus,
    GuidanceStatus,
    Particle,
    Particles,
    PlannerRequest,
    PlannerStatus,
    SlamReset,
    SlamStatus,
)
from lcmtypes import (
    diagnostic_t,
    exploration_cmd_t,
    exploration_progress_t,
    exploration_status_t,
    guidance_status_t,
    mbot_slam_reset_t,
    particle_t,
    particles_t,
    planner_request_t,
    planner_status_t,
    slam_status_t,
)

SLAM_RESET = mirror(
    mbot_slam_reset_t, SlamReset, renames={"mode": "slam_mode", "map_path": "slam_map_location"}
)
SLAM_STATUS = mirror(slam_status_t, SlamStatus, renames={"mode": "slam_mode"})
PLANNER_REQUEST = mirror(planner_request_t, PlannerRequest)
PLANNER_STATUS = mirror(planner_status_t, PlannerStatus)
GUIDANCE_STATUS = mirror(guidance_status_t, GuidanceStatus)
EXPLORATION_CMD = mirror(exploration_cmd_t, ExplorationCommand, renames={"action": "command"})
EXPLORATION_STATUS = mirror(exploration_status_t, ExplorationStatus)
EXPLORATION_PROGRESS = mirror(exploration_progress_t, ExplorationProgress)
DIAGNOSTIC = mirror(diagnostic_t, Diagnostic)
PARTICLE = mirror(particle_t, Particle)
PARTICLES = mirror(particles_t, Particles)
