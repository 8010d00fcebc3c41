"""The robot world in the studies: profile sizes, closed-loop environments of its scenarios."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

from dcil_opt.losses import SoftLossConfig
from sims import RobotEnvironment, generate_robot_episode
from sims.environment import Environment
from sims.raster import RasterSpec
from sims.robot import RobotEpisode, RobotEpisodeConfig

from ..scenario import Scenario
from .base import ProfileSizes, StudyWorld

TEST_SEED_OFFSET = 900_000  # robot test episodes never share a seed with the data sets' episodes

# The robot networks of the smaller profiles see [d_goal, theta_goal] of the paper's MRE measurement
# [v, omega, d_goal, theta_goal], not the previous control. With it, the policies trained on the
# default data copy it: the planned first control equals the applied one to three digits, the robot
# crawls (DCIL's mean command 0.13 m/s against the expert's 0.65-0.83) and DCIL reached no goal of
# the six closed-loop episodes (3 collisions); without it, 3 of 6 (IL and DKM: 4 of 6). The previous
# control still enters the plan through p (the rate bounds the correction enforces). The paper
# profile keeps the paper's measurement.
ROBOT_MEASUREMENT_INPUTS = {"smoke": (2, 3), "default": (2, 3), "paper": None}


class RobotStudy(StudyWorld):
    name = "robot"
    loss: ClassVar[SoftLossConfig] = SoftLossConfig(lambda_g=0.5, lambda_h=0.5)  # paper MRE
    correction_step = 1e-3  # the paper's
    # default: many episodes sampled sparsely. With 40 episodes every 2nd step (2.9k samples), or
    # 120 every step (23k), the validation loss was lowest after 1-6 epochs (memorised scenes)
    # and DCIL reached 12 / 15 of 20 unseen goals with 5 / 3 collisions; 600 every 5th step
    # (24k) kept improving to epoch 6 and, with the final approach labelled, reached 20 / 20.
    sizes: ClassVar[dict[str, ProfileSizes]] = {"smoke": ProfileSizes(6, 3, 48, 3),
                                                "default": ProfileSizes(600, 5, 64, 15),
                                                "paper": ProfileSizes(838, 1, 128, 100)}
    metrics = ("goal_reached", "collision", "duration_s", "kcv_count", "kcv_percent", "planner_error")
    rate, score = "goal_reached", "duration_s"

    def raster(self, size_px: int) -> RasterSpec:
        return RasterSpec(size_px=size_px, px_per_m=size_px / 12.8)  # the paper's 12.8 m robot-centred

    def network(self, profile: str) -> dict[str, Any]:
        return dict(encoder="lenet", measurement_hidden=None, measurement_inputs=ROBOT_MEASUREMENT_INPUTS[profile])

    def dataset_fields(self, profile: str) -> dict[str, Any]:
        # The last H·dt before the goal is labelled by the expert continued past it; without it
        # the learners circled within 1-3 m of goals they never saw approached.
        return {"label_tail": True}

    def environment(self, scenario: Scenario) -> Environment:
        config = RobotEpisodeConfig(time_limit_s=scenario.time_limit_s or RobotEpisodeConfig().time_limit_s)
        episode = generate_robot_episode(TEST_SEED_OFFSET + scenario.seed, config)
        if scenario.margin_depth_m > 0:
            episode = _with_margin_obstacle(episode, scenario.margin_depth_m)
        return RobotEnvironment(episode)

    def scenario_label(self, scenario: Scenario) -> str:
        return f"robot-{scenario.seed}" + (f"-margin{scenario.margin_depth_m:.2f}" if scenario.margin_depth_m else "")

    def test_scenario(self, index: int, time_limit_s: float | None = None, length_m: float | None = None) -> Scenario:
        return Scenario("robot", index, time_limit_s=time_limit_s)


def _with_margin_obstacle(episode: RobotEpisode, depth: float) -> RobotEpisode:
    """The episode with a 1 m obstacle ahead-left of the start, the robot ``depth`` m inside its
    safety distance r_robot + r + margin (but not touching it: depth < margin)."""
    world = episode.world
    if not 0 < depth < world.obstacle_margin:
        raise ValueError(f"Scenario.margin_depth_m must be in (0, {world.obstacle_margin}) m, got {depth}")
    radius = 1.0
    bearing = episode.start[2] + np.pi / 4
    distance = world.robot_radius + radius + world.obstacle_margin - depth
    centre = episode.start[:2] + distance * np.array([np.cos(bearing), np.sin(bearing)])
    return dataclasses.replace(episode, obstacles=np.vstack([episode.obstacles, [*centre, radius]]))
