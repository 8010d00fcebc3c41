"""The robot world in the studies: profile sizes, closed-loop environments of its scenarios."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar, Mapping

import numpy as np

from dcil_opt.losses import SoftLossConfig
from dcil_opt.networks import NetworkShape
from reports import MeanStd, Path2D, Table, method_label
from sims import RobotEnvironment, generate_robot_episode
from sims.environment import Environment
from sims.raster import RasterSpec
from sims.robot import RobotEpisode, RobotEpisodeConfig

from .base import MarginStartWorld, ProfileSizes, StartCounts

# The robot networks of the smaller profiles see [d_goal, theta_goal] of the paper's MRE measurement
# [v, omega, d_goal, theta_goal], not the previous control. With it, the policies trained on the
# default data copy it: the planned first control equals the applied one to three digits, the robot
# crawls (DCIL's mean command 0.13 m/s against the expert's 0.65-0.83) and DCIL reached no goal of
# the six closed-loop episodes (3 collisions); without it, 3 of 6 (IL and DKM: 4 of 6). The previous
# control still enters the plan through p (the rate bounds the correction enforces). The paper
# profile keeps the paper's measurement.
ROBOT_MEASUREMENT_INPUTS = {"smoke": (2, 3), "default": (2, 3), "paper": None}


class RobotStudy(MarginStartWorld):
    name = "robot"
    loss: ClassVar[SoftLossConfig] = SoftLossConfig(lambda_g=0.5, lambda_h=0.5)  # paper MRE
    correction_step = 1e-3  # the paper's
    # default: many episodes sampled sparsely. With 40 episodes every 2nd step (2.9k samples), or
    # 120 every step (23k), the validation loss was lowest after 1-6 epochs (memorised scenes)
    # and DCIL reached 12 / 15 of 20 unseen goals with 5 / 3 collisions; 600 every 5th step
    # (24k) kept improving to epoch 6 and, with the final approach labelled, reached 20 / 20. Then
    # one DAgger round of 120 episodes per method, driven by its own first model: at three seeds the
    # expert data alone left DCIL at 84 % of Table I's goals; one seed with the round reached 90 %.
    sizes: ClassVar[dict[str, ProfileSizes]] = {"smoke": ProfileSizes(6, 3, 48, 3),
                                                "default": ProfileSizes(600, 5, 64, 15, dagger_episodes=120),
                                                "paper": ProfileSizes(838, 1, 128, 100)}
    metrics = ("goal_reached", "collision", "duration_s", "kcv_count", "kcv_percent", "planner_error")
    rate, score = "goal_reached", "duration_s"
    key_metrics = (("GRR [%]", "goal_reached"), ("CR [%]", "collision"), ("KCV [%]", "kcv_percent"),
                   ("time [s]", "duration_s"))
    task_column = ("goal [%]", "goal_reached", 100.0)
    robustness_caption = "the robot spawned inside an obstacle's safety margin (grey: obstacles, dotted: margins)"
    view_margin_m = 2.5  # the robot moves about 1 m in the first seconds (0.2 m/s^2)
    expert_relative: ClassVar[dict[str, str]] = {"time_percent_of_expert": "duration_s"}
    value_ranges = {"duration_s": (0.0, math.inf), "kcv_count": (0.0, math.inf), "kcv_percent": (0.0, 100.0),
                    "time_percent_of_expert": (0.0, math.inf)}
    headline = ("robot: goal reaching rate", "goal_reached", 100.0)
    budget_quality = (("GRR [%]", "goal_reached", 100.0, True), ("CR [%]", "collision", 100.0, False))
    summary_columns = (("GRR", "goal_reached", 100.0), ("CR", "collision", 100.0), ("Time", "time_percent_of_expert", 1.0),
                       ("KCV%", "kcv_percent", 1.0))
    paper_values = {"il": (100.0, 3.94), "sl": (92.0, 6.57), "dcil": (100.0, 0.0)}  # GRR, CR (paper Table I)

    # Closed loop: about twice the expert's time (26 s on average), so a stuck method ends by
    # timeout instead of idling through the world's own blocked window (20 s).
    closed_loop_counts = {"smoke": StartCounts(1, 2.0), "default": StartCounts(30, 50.0), "paper": StartCounts(76, 90.0)}
    infeasible_counts = {"smoke": StartCounts(1, 1.5, (0.05,)), "default": StartCounts(6, 15.0, (0.03, 0.06, 0.09)),
                         "paper": StartCounts(76, 40.0, (0.03, 0.06, 0.09))}

    def raster(self, size_px: int) -> RasterSpec:
        return RasterSpec(size_px=size_px, px_per_m=size_px / 12.8)  # the paper's 12.8 m robot-centred

    def network(self, profile: str) -> dict[str, Any]:
        return dict(network=NetworkShape(encoder="lenet"), measurement_inputs=ROBOT_MEASUREMENT_INPUTS[profile])

    def dataset_fields(self, profile: str) -> dict[str, Any]:
        # The last H·dt before the goal is labelled by the expert continued past it; without it
        # the learners circled within 1-3 m of goals they never saw approached.
        return {"label_tail": True}

    def test_episode(self, seed: int, time_limit_s: float | None) -> RobotEpisode:
        return generate_robot_episode(seed, RobotEpisodeConfig(time_limit_s=time_limit_s or RobotEpisodeConfig().time_limit_s))

    def with_margin(self, episode: RobotEpisode, depth_m: float) -> RobotEpisode:
        return _with_margin_obstacle(episode, depth_m)

    def environment_of(self, episode: RobotEpisode) -> Environment:
        return RobotEnvironment(episode)

    def panel_scene(self, env: Environment) -> dict[str, Any]:
        obstacles = env.episode.obstacles
        margins = obstacles.copy()
        margins[:, 2] += env.world.obstacle_margin + env.world.robot_radius
        paths = [Path2D(_circle(o), "safety distance" if i == 0 else "_safety distance", None, ":", 0.6)
                 for i, o in enumerate(margins)]
        return {"obstacles": obstacles, "paths": paths}

    def closed_loop_table(self, section: Mapping[str, Any]) -> Table:
        rows = []
        for method, entry in section["methods"].items():
            m = entry["metrics"]
            kcv = m["kcv_percent"]["mean"]
            count = sum(row.get("kcv_count", 0) for row in entry["episodes"])
            rows.append((method_label(method), MeanStd.of(m["goal_reached"], 100.0), MeanStd.of(m["collision"], 100.0),
                         MeanStd.of(m["time_percent_of_expert"]), "–" if kcv is None else f"{kcv:.2f} ({count})"))
        return Table("table1_robot", "Closed loop, robot world (paper Table I): GRR ↑, CR ↓, Time (% of the expert's "
                     "time on the episodes both finished) ↓, KCV (% of checks, tolerance 1e-4; total count) ↓. Mean "
                     "± std over episodes and seeds.", ("method", "GRR [%]", "CR [%]", "Time [%]", "KCV [% (#)]"),
                     tuple(rows))


def _circle(disc: np.ndarray) -> np.ndarray:
    angle = np.linspace(0, 2 * np.pi, 60)
    return np.c_[disc[0] + disc[2] * np.cos(angle), disc[1] + disc[2] * np.sin(angle)]


def _with_margin_obstacle(episode: RobotEpisode, depth: float) -> RobotEpisode:
    """The episode with a 1 m obstacle ahead-left of the start, the robot ``depth`` m inside its
    safety distance r_robot + r + margin (but not touching it: depth < margin)."""
    world = episode.world
    if not 0 < depth < world.obstacle_margin:
        raise ValueError(f"Scenario.start.margin_depth_m must be in (0, {world.obstacle_margin}) m, got {depth}")
    radius = 1.0
    bearing = episode.start[2] + np.pi / 4
    distance = world.robot_radius + radius + world.obstacle_margin - depth
    centre = episode.start[:2] + distance * np.array([np.cos(bearing), np.sin(bearing)])
    return dataclasses.replace(episode, obstacles=np.vstack([episode.obstacles, [*centre, radius]]))
