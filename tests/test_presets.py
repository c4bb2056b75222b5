"""The seed's presets next to the defaults, chosen with each node's `--preset` (flags over it)."""

from __future__ import annotations

import math

import pytest

from server.cli_node import node_parser
from server.guidance import config as guidance_config
from server.guidance import node as guidance_node
from server.planning import config as planning_config
from server.planning import node as planning_node
from server.slam import config as slam_config
from server.slam import node as slam_node


def parse(name: str, *argv: str) -> object:
    return node_parser(name).parse_args(["--lcm-url", "udpm://239.255.76.67:7667?ttl=0", *argv])


def test_planner_preset_and_flags_over_it() -> None:
    assert planning_node.config_from_args(parse("planner")) == planning_config.PlannerConfig()
    seed = planning_node.config_from_args(parse("planner", "--preset", "seed"))
    assert seed == planning_config.SEED
    assert (seed.step_costs, seed.heuristic, seed.clearance_weight) == ("uniform", "chebyshev", 0)
    tuned = planning_node.config_from_args(
        parse("planner", "--preset", "seed", "--inflation-radius-m", "0.1", "--unknown-blocked")
    )
    assert tuned.step_costs == "uniform" and tuned.inflation_radius_m == 0.1
    assert not tuned.unknown_as_free


def test_slam_preset_and_params_over_it() -> None:
    service = slam_node.build_service(parse("slam", "--preset", "seed", "--param", "seed=3"))
    cfg = service.slam.config
    assert cfg.cell_size_m == pytest.approx(0.01)  # the seed's 1 cm cells, 800 x 800
    assert (cfg.hole_width_mm, cfg.sigma_xy_mm, cfg.sigma_theta_deg) == (600.0, 100.0, 20.0)
    assert (cfg.map_quality, cfg.max_search_iter, cfg.deskew) == (50, 1000, False)
    assert cfg.seed == 3
    default = slam_node.build_service(parse("slam")).slam.config
    assert default == slam_config.MAEBOT_NODE


def test_guidance_preset_and_flags_over_it() -> None:
    assert guidance_node.config_from_args(parse("guidance")) == guidance_config.GuidanceConfig()
    seed = guidance_node.config_from_args(
        parse("guidance", "--preset", "seed", "--max-speed", "0.2")
    )
    assert seed.max_speed_m_s == 0.2
    assert seed.turn_exit_angle_rad == pytest.approx(math.radians(1.0))
    assert seed.goal_tolerance_m == 0.05 and seed.lookahead_max_m == 0.05


def test_unknown_preset_is_refused() -> None:
    with pytest.raises(SystemExit):
        parse("planner", "--preset", "nope")
