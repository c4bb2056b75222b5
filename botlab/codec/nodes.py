"""What the worker nodes (SLAM, planner, guidance, explorer) publish and obey."""

from __future__ import annotations

from botlab.codec.core import Codec, register, s_to_us, us_to_s
from botlab.codec.geometry import pose_from_lcm, pose_to_lcm
from botlab.codes import (
    ExplorationAction,
    ExplorationResult,
    ExplorationState,
    GuidanceState,
    PlanCode,
    SlamMode,
)
from botlab.messages import (
    ExplorationCommand,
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
    exploration_cmd_t,
    exploration_status_t,
    guidance_status_t,
    mbot_slam_reset_t,
    particle_t,
    particles_t,
    planner_request_t,
    planner_status_t,
    slam_status_t,
)


def slam_reset_to_lcm(reset: SlamReset) -> mbot_slam_reset_t:
    msg = mbot_slam_reset_t()
    msg.utime = s_to_us(reset.t)
    msg.slam_mode = int(reset.mode)
    msg.slam_map_location = reset.map_path
    msg.retain_pose = bool(reset.retain_pose)
    return msg


def slam_reset_from_lcm(msg: mbot_slam_reset_t) -> SlamReset:
    return SlamReset(
        SlamMode(msg.slam_mode),
        str(msg.slam_map_location),
        bool(msg.retain_pose),
        us_to_s(msg.utime),
    )


def slam_status_to_lcm(status: SlamStatus) -> slam_status_t:
    msg = slam_status_t()
    msg.utime = s_to_us(status.t)
    msg.slam_mode = int(status.mode)
    msg.map_path = status.map_path
    return msg


def slam_status_from_lcm(msg: slam_status_t) -> SlamStatus:
    return SlamStatus(SlamMode(msg.slam_mode), str(msg.map_path), us_to_s(msg.utime))


def planner_request_to_lcm(request: PlannerRequest) -> planner_request_t:
    msg = planner_request_t()
    msg.utime = s_to_us(request.t)
    msg.goal = pose_to_lcm(request.goal)
    msg.require_plan = bool(request.require_plan)
    return msg


def planner_request_from_lcm(msg: planner_request_t) -> PlannerRequest:
    return PlannerRequest(pose_from_lcm(msg.goal), bool(msg.require_plan), us_to_s(msg.utime))


def planner_status_to_lcm(status: PlannerStatus) -> planner_status_t:
    msg = planner_status_t()
    msg.utime = s_to_us(status.t)
    msg.result = int(status.result)
    msg.goal = pose_to_lcm(status.goal)
    msg.num_waypoints = status.num_waypoints
    msg.path_length_m = status.path_length_m
    msg.plan_time_ms = status.plan_time_ms
    msg.replans = status.replans
    msg.message = status.message
    return msg


def planner_status_from_lcm(msg: planner_status_t) -> PlannerStatus:
    return PlannerStatus(
        result=PlanCode(msg.result),
        goal=pose_from_lcm(msg.goal),
        num_waypoints=int(msg.num_waypoints),
        path_length_m=float(msg.path_length_m),
        plan_time_ms=float(msg.plan_time_ms),
        replans=int(msg.replans),
        message=str(msg.message),
        t=us_to_s(msg.utime),
    )


def guidance_status_to_lcm(status: GuidanceStatus) -> guidance_status_t:
    msg = guidance_status_t()
    msg.utime = s_to_us(status.t)
    msg.state = int(status.state)
    msg.goal = pose_to_lcm(status.goal)
    msg.distance_to_goal_m = status.distance_to_goal_m
    msg.cross_track_m = status.cross_track_m
    msg.replan_requests = status.replan_requests
    msg.recoveries = status.recoveries
    msg.message = status.message
    return msg


def guidance_status_from_lcm(msg: guidance_status_t) -> GuidanceStatus:
    return GuidanceStatus(
        state=GuidanceState(msg.state),
        goal=pose_from_lcm(msg.goal),
        distance_to_goal_m=float(msg.distance_to_goal_m),
        cross_track_m=float(msg.cross_track_m),
        replan_requests=int(msg.replan_requests),
        recoveries=int(msg.recoveries),
        message=str(msg.message),
        t=us_to_s(msg.utime),
    )


def exploration_cmd_to_lcm(cmd: ExplorationCommand) -> exploration_cmd_t:
    msg = exploration_cmd_t()
    msg.utime = s_to_us(cmd.t)
    msg.command = int(cmd.action)
    msg.return_home = bool(cmd.return_home)
    return msg


def exploration_cmd_from_lcm(msg: exploration_cmd_t) -> ExplorationCommand:
    return ExplorationCommand(
        ExplorationAction(msg.command), bool(msg.return_home), us_to_s(msg.utime)
    )


def exploration_status_to_lcm(status: ExplorationStatus) -> exploration_status_t:
    msg = exploration_status_t()
    msg.utime = s_to_us(status.t)
    msg.state, msg.status = int(status.state), int(status.status)
    return msg


def exploration_status_from_lcm(msg: exploration_status_t) -> ExplorationStatus:
    return ExplorationStatus(
        ExplorationState(msg.state), ExplorationResult(msg.status), us_to_s(msg.utime)
    )


def particle_to_lcm(particle: Particle) -> particle_t:
    msg = particle_t()
    msg.pose = pose_to_lcm(particle.pose)
    msg.parent_pose = pose_to_lcm(particle.parent_pose)
    msg.weight = particle.weight
    return msg


def particle_from_lcm(msg: particle_t) -> Particle:
    return Particle(pose_from_lcm(msg.pose), pose_from_lcm(msg.parent_pose), float(msg.weight))


def particles_to_lcm(particles: Particles) -> particles_t:
    msg = particles_t()
    msg.utime = s_to_us(particles.t)
    msg.particles = [particle_to_lcm(p) for p in particles.particles]
    msg.num_particles = len(msg.particles)
    return msg


def particles_from_lcm(msg: particles_t) -> Particles:
    return Particles(tuple(particle_from_lcm(p) for p in msg.particles), us_to_s(msg.utime))


SLAM_RESET = register(Codec(mbot_slam_reset_t, SlamReset, slam_reset_to_lcm, slam_reset_from_lcm))
SLAM_STATUS = register(Codec(slam_status_t, SlamStatus, slam_status_to_lcm, slam_status_from_lcm))
PLANNER_REQUEST = register(
    Codec(planner_request_t, PlannerRequest, planner_request_to_lcm, planner_request_from_lcm)
)
PLANNER_STATUS = register(
    Codec(planner_status_t, PlannerStatus, planner_status_to_lcm, planner_status_from_lcm)
)
GUIDANCE_STATUS = register(
    Codec(guidance_status_t, GuidanceStatus, guidance_status_to_lcm, guidance_status_from_lcm)
)
EXPLORATION_CMD = register(
    Codec(exploration_cmd_t, ExplorationCommand, exploration_cmd_to_lcm, exploration_cmd_from_lcm)
)
EXPLORATION_STATUS = register(
    Codec(
        exploration_status_t,
        ExplorationStatus,
        exploration_status_to_lcm,
        exploration_status_from_lcm,
    )
)
PARTICLE = register(Codec(particle_t, Particle, particle_to_lcm, particle_from_lcm))
PARTICLES = register(Codec(particles_t, Particles, particles_to_lcm, particles_from_lcm))
