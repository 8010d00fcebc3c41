"""The robot world's suite: DWA expert episodes among random obstacles, the flatness tracker,
goal-reaching metrics (paper Table I)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Mapping

import numpy as np

from .diagnosis import robot_failure
from .dwa import DwaExpert
from .environment import Environment, EpisodeRecord, Outcome
from .metrics import kinematic_violations
from .raster import RasterSpec, occupancy_raster
from .robot import RobotEnvironment, RobotEpisodeConfig, generate_robot_episode
from .simulator import Controller
from .trackers import Tracker, UnicycleFlatnessTracker
from .world_suite import PLANNER_ERROR, DataSpec, SimWorld


@dataclass(frozen=True)
class RobotRowMetrics:
    """The robot world's entries of an episode's result row (paper Table I)."""

    failure: str  # sims.diagnosis' circumstance, or "planner_error"
    goal_reached: bool
    collision: bool
    kcv_count: int  # kinematic constraint violations of the plans (sims.metrics)
    kcv_checks: int
    kcv_percent: float


class RobotSim(SimWorld):
    name = "robot"
    default_raster: ClassVar[RasterSpec] = RasterSpec()
    animation_view_m = 30.0
    scene_arrays: ClassVar[Mapping[str, tuple[str, int]]] = {"obstacles": ("obstacle_offsets", 3)}
    metrics_type: ClassVar[type] = RobotRowMetrics
    gym_id = "RobotNavigation"
    episode_config_type: ClassVar[type] = RobotEpisodeConfig
    keyed_in_every_dataset = True

    def data_episode(self, spec: DataSpec, index: int) -> tuple[Environment, Controller]:
        episode = generate_robot_episode(spec.seed * 100_003 + index, spec.episode_config)
        return RobotEnvironment(episode), DwaExpert()

    def episode_scene(self, env: Environment) -> dict[str, np.ndarray]:
        return {"obstacles": env.episode.obstacles}  # every obstacle, not only the NLP's nearest

    def sample_image(self, spec: DataSpec, episode: int, scene: Mapping[str, np.ndarray], arclength_m: float,
                     time_s: float, state: np.ndarray) -> np.ndarray:
        return occupancy_raster(scene["obstacles"], state, spec.raster_spec).astype(np.uint8)

    def expert(self) -> Controller:
        return DwaExpert()

    def tracker(self) -> Tracker:
        return UnicycleFlatnessTracker()

    def gym_environment(self, seed: int, episode_config: RobotEpisodeConfig = RobotEpisodeConfig()) -> Environment:
        return RobotEnvironment(generate_robot_episode(seed, episode_config))

    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        world = self.structure()
        return (np.array([world.speed_bounds[0], world.yaw_rate_bounds[0]]),
                np.array([world.speed_bounds[1], world.yaw_rate_bounds[1]]))

    def measurement_bounds(self, episode_config: RobotEpisodeConfig = RobotEpisodeConfig()) -> tuple[np.ndarray, np.ndarray]:
        (v_low, w_low), (v_high, w_high) = self.action_bounds()
        reach = 2.0 * episode_config.arena_size  # m, farther than any goal can be
        return np.array([v_low, w_low, 0.0, -np.pi]), np.array([v_high, w_high, reach, np.pi])

    def episode_metrics(self, env: Environment, record: EpisodeRecord) -> RobotRowMetrics:
        kcv = kinematic_violations(record)
        return RobotRowMetrics(
            failure=robot_failure(record, env.episode.goal, env.episode.obstacles, env.world.robot_radius),
            goal_reached=record.outcome is Outcome.GOAL,
            collision=record.outcome is Outcome.COLLISION or any("collision" in s.events for s in record.steps),
            kcv_count=kcv.count, kcv_checks=kcv.checks, kcv_percent=kcv.percent)

    def failed_episode_metrics(self) -> RobotRowMetrics:
        return RobotRowMetrics(PLANNER_ERROR, goal_reached=False, collision=False, kcv_count=0, kcv_checks=0,
                               kcv_percent=0.0)
